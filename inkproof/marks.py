"""Die lines over the proof: cutting, creasing and perforating planes drawn as thin coloured lines.

The cutter's and creaser's paths are not printed, but a proof of a folding carton without them hides
where the sheet will be cut and folded. They are drawn over the finished (display-encoded) proof,
where the plane has coverage, with the plane's own line width as the file draws it (a 0.25 pt
hairline is about one pixel at 300 dpi):

| role        | colour (display-encoded RGB) | line   |
|-------------|------------------------------|--------|
| cutting     | red (1, 0, 0)                | solid  |
| creasing    | blue (0, 0, 1)               | dashed |
| perforating | red (1, 0, 0)                | dashed |

opacity α = ``MARK_OPACITY`` · min(1, 2 · coverage) (an anti-aliased hairline of coverage ≥ 0.5 is
drawn at full strength); dashes are ``DASH_MM`` on, ``DASH_MM`` off, along x and y (cells of a
checkerboard of that pitch on the page, so a dashed line's pattern is fixed to the sheet and
identical in a whole-page and a banded proof). Other technical planes (dimensions, annotation…) and
finishes are listed, never drawn. ``--no-marks`` turns the overlay off (``RenderSettings.marks``).
The live viewer draws the same lines into its diffuse layer (display-linear, before its gloss).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from inkproof.job import MM_PER_INCH

__all__ = ["DASH_MM", "MARK_COLOURS", "MARK_OPACITY", "draw_marks"]

#: Line colour per role, display RGB in [0, 1]: red is the die-line colour of packaging CAD
#: (ArtiosCAD, Esko), blue sets creases apart from cuts. Components 0 and 1 only, so the colour is
#: the same display-encoded and display-linear (the live viewer draws them into its linear layer).
MARK_COLOURS = {"cutting": (1.0, 0.0, 0.0), "creasing": (0.0, 0.0, 1.0), "perforating": (1.0, 0.0, 0.0)}
#: Roles drawn dashed.
DASHED = frozenset({"creasing", "perforating"})
#: Dash length and gap on the sheet (mm): the 1–3 mm of crease and perforation symbols in CAD output.
DASH_MM = 1.5
#: Most the overlay hides of the proof under it (the artwork stays readable under a line).
MARK_OPACITY = 0.9


def _dash_mask(rows: int, cols: int, row0: int, dpi: tuple[float, float]) -> np.ndarray:
    """rows×cols bool: True on the 'on' cells of a checkerboard of pitch ``DASH_MM`` on the page."""
    px = DASH_MM * dpi[0] / MM_PER_INCH, DASH_MM * dpi[1] / MM_PER_INCH
    cx = (np.arange(cols) / max(px[0], 1.0)).astype(np.int64)
    cy = ((np.arange(rows) + row0) / max(px[1], 1.0)).astype(np.int64)
    return ((cy[:, None] + cx[None, :]) % 2) == 0


def draw_marks(rgb_encoded: np.ndarray, planes: Sequence, *, dpi: tuple[float, float], row0: int = 0,
               full_scale: float = 1.0) -> np.ndarray:
    """``rgb_encoded`` (H×W×3, display-encoded; float in [0, ``full_scale``] or integer codes with
    ``full_scale`` = 2^bits − 1) with the drawn planes (``TechnicalPlane`` planes whose role is cutting,
    creasing or perforating; their ``coverage`` float32 [0, 1] H×W, the rows ``row0``… of the page)
    drawn over it. Returns a new array of the input's dtype; the input is not changed. Planes of other
    roles are ignored."""
    drawn = [p for p in planes if getattr(p.cls, "role", None) in MARK_COLOURS]
    if not drawn:
        return rgb_encoded
    h, w = rgb_encoded.shape[:2]
    out = rgb_encoded.astype(np.float32)
    dash = None
    for plane in drawn:
        cov = np.asarray(plane.coverage)
        if cov.dtype == np.uint8:
            cov = cov.astype(np.float32) / 255.0
        alpha = MARK_OPACITY * np.minimum(1.0, 2.0 * cov.astype(np.float32))
        role = plane.cls.role
        if role in DASHED:
            dash = _dash_mask(h, w, row0, dpi) if dash is None else dash
            alpha = np.where(dash, alpha, 0.0)
        if not alpha.any():
            continue
        colour = np.asarray(MARK_COLOURS[role], np.float32) * np.float32(full_scale)
        a = alpha[..., None].astype(np.float32)
        out = out * (1.0 - a) + colour * a
    if np.issubdtype(rgb_encoded.dtype, np.integer):
        return np.clip(np.rint(out), 0, full_scale).astype(rgb_encoded.dtype)
    return out.astype(rgb_encoded.dtype)
