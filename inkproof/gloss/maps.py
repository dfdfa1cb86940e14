"""Gloss maps: where the metal is and what it is like, computed once per job.

Only pixels with metallic ink are kept (sparse: flat ``index`` into the H×W page plus per-pixel
arrays), so every later gloss cost follows the metallic area, not the page area.

    metallic  = min(1, Σ_i c_i · m_i)               c_i coverage, m_i metal_fraction of metallic ink i
    f0        = Σ_i w_i · f0_i / Σ_i w_i,  w_i = c_i · m_i   (display primaries, linear)
    roughness = Σ_i w_i · r_i / Σ_i w_i
    f82_tint  = Σ_i w_i · t_i / Σ_i w_i,  t_i = shading.f82_tint_from_nk(metal_n, metal_k) of ink i
                (1, 1, 1 — Schlick's F — for an ink without a complex index); None if no ink has one.
                A ratio of two reflectances per channel, kept as it is in the display's primaries.
    f0       *= T_process  where the process inks are printed over the metal (print order):
                T_process = rgb_process / rgb_paper, clipped to [0, 1] (transparent process ink filters
                the light on its way to the metal and back, as in the diffuse model)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from inkproof.color.icc import display_from_xyz_d50
from inkproof.gloss.shading import f82_tint_from_nk
from inkproof.inks import Ink
from inkproof.job import Job


@dataclass(frozen=True)
class GlossMaps:
    """Sparse gloss maps of a page of ``shape`` (H, W). ``index``: (N,) int64 flat pixel indices with
    metal; ``metallic`` (N,) in (0, 1]; ``f0`` (N, 3) linear display RGB in [0, 1]; ``roughness`` (N,)
    perceptual in [0, 1]; ``f82_tint`` (N, 3) the F82 tint (``shading.F_F82``) or None (Schlick)."""

    shape: tuple[int, int]
    index: np.ndarray
    metallic: np.ndarray
    f0: np.ndarray
    roughness: np.ndarray
    f82_tint: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int(self.index.size)

    def coverage_fraction(self) -> float:
        h, w = self.shape
        return self.count / float(max(h * w, 1))


def rec709_to_display(display: str) -> np.ndarray:
    """3×3 matrix linear Rec. 709 (sRGB primaries) → linear ``display`` primaries (via XYZ D50)."""
    return (display_from_xyz_d50(display) @ np.linalg.inv(display_from_xyz_d50("sRGB"))).astype(np.float32)


def gloss_maps(job: Job, inks: dict[str, Ink], *, display: str = "sRGB",
               rgb_process: np.ndarray | None = None, rgb_paper: np.ndarray | None = None) -> GlossMaps:
    """Gloss maps of ``job`` given the resolved ``inks`` (separation name → Ink).

    ``rgb_process`` (H×W×3 display linear, the process-only proof) and ``rgb_paper`` (3,) are needed
    only when process ink is printed over a metallic ink (it then tints f0).
    """
    h, w = job.shape
    metal_seps = [(i, s) for i, s in enumerate(job.separations) if inks[s.name].is_metallic]
    if not metal_seps:
        empty = np.zeros(0, np.float32)
        return GlossMaps((h, w), np.zeros(0, np.int64), empty, np.zeros((0, 3), np.float32), empty)
    any_metal = np.zeros(h * w, bool)
    for _, s in metal_seps:
        any_metal |= s.coverage.reshape(-1) > 0.0
    index = np.flatnonzero(any_metal)
    to_display = rec709_to_display(display)
    weight_sum = np.zeros(index.size, np.float32)
    f0 = np.zeros((index.size, 3), np.float32)
    rough = np.zeros(index.size, np.float32)
    has_index = any(inks[s.name].metal_n is not None for _, s in metal_seps)
    tint = np.zeros((index.size, 3), np.float32) if has_index else None
    for _, s in metal_seps:
        ink = inks[s.name]
        wgt = s.coverage.reshape(-1)[index] * np.float32(ink.metal_fraction)
        weight_sum += wgt
        f0 += wgt[:, None] * (np.asarray(ink.metal_f0, np.float32) @ to_display.T)
        rough += wgt * np.float32(ink.roughness)
        if tint is not None:
            t = (f82_tint_from_nk(ink.metal_n, ink.metal_k) if ink.metal_n is not None
                 else np.ones(3, np.float32))
            tint += wgt[:, None] * t
    safe = np.maximum(weight_sum, np.float32(1e-12))
    f0 = np.clip(f0 / safe[:, None], 0.0, 1.0)
    rough = rough / safe
    if tint is not None:
        tint = (tint / safe[:, None]).astype(np.float32)
    first_process = next((i for i, s in enumerate(job.separations) if s.is_process), None)
    first_metal = metal_seps[0][0]
    if first_process is not None and first_metal < first_process and rgb_process is not None:
        t = rgb_process.reshape(-1, 3)[index] / np.maximum(np.asarray(rgb_paper, np.float32), 1e-6)
        f0 = f0 * np.clip(t, 0.0, 1.0)
    metallic = np.minimum(weight_sum, 1.0).astype(np.float32)
    return GlossMaps((h, w), index.astype(np.int64), metallic, f0.astype(np.float32), rough.astype(np.float32),
                     tint)
