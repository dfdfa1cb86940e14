"""Bloom: light above display white spread into a glare halo, before the highlight clamp.

A display cannot show a highlight brighter than its white; the eye tells one by the veiling glare
around it (light scattered in the cornea, lens and retina: Spencer, Shirley, Zimmerman & Greenberg
1995, "Physically-based glare effects for digital images", SIGGRAPH, §2–3). Games and renderers
imitate it with a sum of Gaussian blurs of increasing width of the over-bright part (the "dual
filter" / mip-chain bloom). Here, on unbounded display-linear RGB before ``clamp_highlights``:

1. luminance Y = the display's Y row of RGB → XYZ (so Y = 1 is display white);
2. the excess over white, e = rgb · max(Y − 1, 0) / Y — the same chromaticity, the part the display
   cannot show (0 wherever Y ≤ 1);
3. its spread, g = Σ_i w_i · G(σ_i) ⊛ e, with ``BLOOM_SIGMA_MM`` and ``BLOOM_WEIGHTS``: Gaussian
   widths of 0.1°, 0.4° and 1.6° of visual angle at the reference viewing distance
   ``BLOOM_DISTANCE_MM`` (500 mm, the default eye), i.e. 0.87, 3.5 and 14 mm on the screen — a
   three-term stand-in for the glare PSF's core, halo and long tail (weights 0.5, 0.3, 0.2);
   The excess that is spread is capped per pixel at ``BLOOM_MAX_EXCESS`` (Y of e scaled down to at
   most that much display white, the rest left for the clamp): a recovered window or lamp can be
   50× display white, and spreading all of it veils the whole print — glare tells "brighter than
   white", it must not hide the job;
4. out = rgb − s·e + s·g, s = the strength (``--bloom``, 0…1, default ``BLOOM_DEFAULT``): the share
   of the excess that is scattered instead of clipped.

Energy-conserving: Σ g = Σ e exactly (the blurred excess is rescaled to the excess's total, which
border reflection and the pyramid resampling change by < 1 %), so bloom moves light, it does not
add it; s = 0 is the identity, and so is any picture with nothing above white. Wide blurs run on an
area-downsampled copy (σ ≥ ``MIN_SIGMA_PX`` px there) and are bilinearly upsampled (OpenCV).
The clamp then maps what remains above white (step 4 keeps the core at Y ≥ 1) hue-preservingly.
"""

from __future__ import annotations

import numpy as np

#: Reference viewing distance (mm) at which the glare widths in visual angle become screen mm.
BLOOM_DISTANCE_MM = 500.0
#: Gaussian σ of the glare terms in visual angle, degrees (core, halo, tail).
BLOOM_SIGMA_DEG = (0.1, 0.4, 1.6)
#: The same on the screen at BLOOM_DISTANCE_MM, mm.
BLOOM_SIGMA_MM = tuple(float(BLOOM_DISTANCE_MM * np.tan(np.radians(s))) for s in BLOOM_SIGMA_DEG)
#: Share of the scattered light in each term (sum 1).
BLOOM_WEIGHTS = (0.5, 0.3, 0.2)
#: Default strength: half of the light above white is scattered, half stays to be clamped.
BLOOM_DEFAULT = 0.5
#: Most luminance (display white = 1) of one pixel's excess that is spread; above it the excess
#: stays in place for the clamp (step 2 of the module docstring).
BLOOM_MAX_EXCESS = 1.0
#: Smallest σ (px) a blur runs at before its picture is downsampled by two.
MIN_SIGMA_PX = 2.0


def display_luminance_row(display: str = "sRGB") -> np.ndarray:
    """(3,) float32: Y (display white = 1) of display-linear RGB for ``display``."""
    from inkproof.color.icc import display_from_xyz_d50

    xyz_from_rgb = np.linalg.inv(display_from_xyz_d50(display))
    row = xyz_from_rgb[1]
    return (row / row.sum()).astype(np.float32)


def excess_over_white(rgb_linear: np.ndarray, display: str = "sRGB") -> np.ndarray:
    """The part of unbounded display-linear RGB (..., 3) above display white: rgb · max(Y − 1, 0) / Y,
    float32 ≥ 0, 0 where Y ≤ 1 (step 2 of the module docstring)."""
    rgb = np.maximum(np.asarray(rgb_linear, np.float32), 0.0)
    y = rgb @ display_luminance_row(display)
    share = np.where(y > 1.0, (y - 1.0) / np.maximum(y, 1e-30), 0.0).astype(np.float32)
    return rgb * share[..., None]


def _gaussian(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur of H×W×3 with σ in px (reflecting borders), on a downsampled copy when wide."""
    import cv2

    h, w = image.shape[:2]
    factor = 1
    while sigma_px / (factor * 2) >= MIN_SIGMA_PX and min(h, w) // (factor * 2) >= 4:
        factor *= 2
    small = image if factor == 1 else cv2.resize(image, (max(1, w // factor), max(1, h // factor)),
                                                 interpolation=cv2.INTER_AREA)
    blurred = cv2.GaussianBlur(small, (0, 0), sigma_px / factor, borderType=cv2.BORDER_REFLECT)
    if factor == 1:
        return blurred
    return cv2.resize(blurred, (w, h), interpolation=cv2.INTER_LINEAR)


def bloom(rgb_linear: np.ndarray, *, strength: float = BLOOM_DEFAULT, pixel_mm: float | tuple[float, float],
          display: str = "sRGB") -> np.ndarray:
    """Spread the light above display white of an H×W×3 display-linear picture (module docstring).

    Domain: ``rgb_linear`` H×W×3 float, unbounded (negative channels count as 0 for the excess);
    ``strength`` in [0, 1]; ``pixel_mm`` the pixel pitch on the screen (one value or (x, y)).
    Range: H×W×3 float32, same total energy per channel. ``strength`` 0, or nothing above white:
    the input itself (float32). Reference: Spencer et al. 1995; docs/model.md §Bloom.
    """
    rgb = np.asarray(rgb_linear, np.float32)
    s = float(strength)
    if not 0.0 <= s <= 1.0 or not np.isfinite(s):
        raise ValueError(f"bloom strength must be in [0, 1], got {strength!r}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"bloom needs an H×W×3 picture, got {rgb.shape}")
    if s == 0.0:
        return rgb
    excess = excess_over_white(rgb, display)
    y_excess = excess @ display_luminance_row(display)
    excess *= np.minimum(1.0, BLOOM_MAX_EXCESS / np.maximum(y_excess, 1e-30)).astype(np.float32)[..., None]
    total = excess.reshape(-1, 3).sum(axis=0, dtype=np.float64)
    if not total.any():
        return rgb
    px, py = (pixel_mm, pixel_mm) if np.ndim(pixel_mm) == 0 else pixel_mm
    pitch = float(np.sqrt(float(px) * float(py)))
    spread = np.zeros_like(excess)
    for sigma_mm, weight in zip(BLOOM_SIGMA_MM, BLOOM_WEIGHTS):
        spread += np.float32(weight) * _gaussian(excess, sigma_mm / pitch)
    got = spread.reshape(-1, 3).sum(axis=0, dtype=np.float64)
    spread *= np.where(got > 0, total / np.where(got > 0, got, 1.0), 0.0).astype(np.float32)
    return rgb + np.float32(s) * (spread - excess)
