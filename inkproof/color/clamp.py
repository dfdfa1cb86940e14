"""Highlight clamping: unbounded display-linear RGB → [0, 1] so that a highlight keeps its hue.

Naive per-channel clipping (``method="clip"``) turns a bright gold highlight into a yellowish white:
the paper's example (Wucharz & Loviscach 2010, §4) is internal colour (1.9, 1.5, 0.9) displayed as
(1.0, 1.0, 0.9). ``method="hue"`` (default) instead, for every colour whose largest channel exceeds 1:

1. scale it down by its largest channel, c = rgb / max(rgb). Scaling XYZ by k scales CIELAB a*, b* by
   k^(1/3), so the CIELAB hue angle is unchanged and c lies on the display gamut's surface;
2. give back lightness by moving c towards white in CIELAB along the straight line
   Lab' = Lab_c + s·(Lab_white − Lab_c), which keeps the hue angle exactly (a*, b* scale by 1 − s),
   with s chosen so that L' reaches the unclamped colour's lightness (at most 100), but never more than
   :func:`whitening_limit` of its largest channel: growing with log2 of it from 0 at white to
   ``MAX_WHITENING`` at ``WHITENING_FULL_STOPS`` over it — at least half the chroma survives, so the
   highlight still reads as gold, and a highlight a few times white keeps most of it;
3. where that chord leaves the gamut (it can, by up to ~15 %), scale down again by the largest channel.

In-gamut colours are returned unchanged (identity); the map is continuous (s → 0 as max(rgb) → 1).
Negative channels (colours outside the display gamut, not highlights) are clipped to 0 first.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from inkproof.color.icc import display_from_xyz_d50, lab_to_xyz, xyz_to_lab

#: Largest share of chroma traded for lightness (step 2). 0.5 keeps at least half the chroma: enough
#: for gold to stay gold at L* ≈ 90, where the sRGB gamut still holds a* ≈ 4, b* ≈ 26.
MAX_WHITENING = 0.5
#: The whitening reaches MAX_WHITENING only this many stops over display white (64×: a bare bulb's
#: core, the sun; a recovered window sits at 17–55×), growing with log2 of the peak below it, so a
#: highlight's roll-off spans the range of light a webcam environment has instead of a step at
#: 1.25× white (docs/model.md §9.2).
WHITENING_FULL_STOPS = 6.0
_LAB_WHITE = np.array([100.0, 0.0, 0.0], np.float32)
#: Inputs larger than this are treated as this (keeps float32 maths finite; 1e6 × paper white).
_HUGE = 1.0e6


def clamp_highlights(rgb_linear: np.ndarray, *, method: Literal["hue", "clip"] = "hue",
                     display: str = "sRGB") -> np.ndarray:
    """Map unbounded display-linear RGB (..., 3) into [0, 1].

    Domain: any float (NaN → 0, ±inf → 0 / huge). Range: [0, 1] float32. ``display`` names the
    primaries (needed for the CIELAB hue). Reference: module docstring; docs/model.md §Clamp.
    """
    rgb = np.nan_to_num(np.asarray(rgb_linear, np.float32), nan=0.0, posinf=_HUGE, neginf=0.0)
    rgb = np.clip(rgb, 0.0, _HUGE)
    if method == "clip":
        return np.minimum(rgb, 1.0)
    if method != "hue":
        raise ValueError(f"method must be 'hue' or 'clip', got {method!r}")
    out = rgb.copy()
    peak = rgb.max(axis=-1)
    over = peak > 1.0
    if not over.any():
        return out
    src = rgb[over]
    xyz_from_rgb = np.linalg.inv(display_from_xyz_d50(display)).astype(np.float32)
    lab_src = xyz_to_lab(src @ xyz_from_rgb.T)
    scaled = src / peak[over][:, None]
    lab_c = xyz_to_lab(scaled @ xyz_from_rgb.T)
    target_l = np.minimum(lab_src[:, 0], 100.0)
    room = np.maximum(100.0 - lab_c[:, 0], 1e-6)
    s = np.minimum(np.clip((target_l - lab_c[:, 0]) / room, 0.0, None),
                   whitening_limit(peak[over]))[:, None]
    lab_new = lab_c + s * (_LAB_WHITE - lab_c)
    rgb_new = lab_to_xyz(lab_new) @ display_from_xyz_d50(display).T
    rgb_new = rgb_new / np.maximum(rgb_new.max(axis=-1), 1.0)[:, None]
    out[over] = np.clip(rgb_new, 0.0, 1.0)
    return out


def whitening_limit(peak) -> np.ndarray:
    """The largest share of chroma step 2 may trade for lightness at a colour whose largest
    channel is ``peak``: ``MAX_WHITENING`` · clip(log2(peak) / ``WHITENING_FULL_STOPS``, 0, 1).

    Domain: peak ≥ 0 (display-linear, white = 1). Range: [0, MAX_WHITENING]; 0 at and below
    white (continuous with the identity), MAX_WHITENING from 2^WHITENING_FULL_STOPS on.
    """
    stops = np.log2(np.maximum(np.asarray(peak, np.float32), 1.0))
    return np.float32(MAX_WHITENING) * np.clip(stops / np.float32(WHITENING_FULL_STOPS), 0.0, 1.0)


def clamp_difference(encoded_a: np.ndarray, encoded_b: np.ndarray, index: np.ndarray, *,
                     display: str = "sRGB", bits: int = 8) -> tuple[float, float]:
    """How two clampings of one view differ at pixels ``index`` (flat indices into H×W).

    Domain: ``encoded_a``, ``encoded_b`` H×W×3 display-encoded [0, 1] (``render.finish`` output).
    Range: (share of the pixels whose ``bits``-bit code differs in any channel, 0…1; the largest
    CIELAB D50 hue-angle difference among those pixels, degrees, 0…180). ``inkproof demo`` prints
    it for ``--clamp hue`` against ``--clamp clip``.
    """
    from inkproof.color.icc import transfer_decode
    from inkproof.output import quantize

    index = np.asarray(index, np.int64)
    if index.size == 0:
        return 0.0, 0.0
    differ = (quantize(encoded_a, bits) != quantize(encoded_b, bits)).any(axis=-1).reshape(-1)[index]
    if not differ.any():
        return 0.0, 0.0
    xyz_from_rgb = np.linalg.inv(display_from_xyz_d50(display)).astype(np.float32)
    hues = []
    for encoded in (encoded_a, encoded_b):
        rgb = transfer_decode(np.asarray(encoded, np.float32).reshape(-1, 3)[index[differ]], display)
        lab = xyz_to_lab(rgb @ xyz_from_rgb.T)
        hues.append(np.degrees(np.arctan2(lab[:, 2], lab[:, 1])))
    dh = np.abs((hues[0] - hues[1] + 180.0) % 360.0 - 180.0)
    return float(differ.mean()), float(dh.max())
