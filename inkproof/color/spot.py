"""A spot ink's colour as the job file gives it (``inkproof.job.SpotHint``) → CIELAB D50.

| space | values | conversion |
|---|---|---|
| ``Lab`` | L* 0–100, a*, b* | as given (CIELAB D50: a PDF Lab alternate read by MuPDF through its white point, Photoshop's Lab) |
| ``CMYK`` | ink fractions 0–1 | the press profile (``inkproof.color.icc.cmyk_to_lab``, the render's intent), as process ink of those values would print |
| ``RGB`` | sRGB-encoded 0–1 | IEC 61966-2-1 sRGB → XYZ, Bradford D65 → D50, CIELAB (colour-science) |
| ``HSB`` | hue (turns), saturation, brightness 0–1 | to sRGB (``colorsys.hsv_to_rgb``), then as RGB |
| ``Gray`` | black ink fraction 0–1 (Photoshop) | CMYK (0, 0, 0, k) through the press profile |

A PDF alternate in any other space (ICCBased, CalRGB, Lab with another white point) has already
been read into CIELAB D50 by MuPDF (``inkproof.io.pdf.page_colorants``). Other spaces (Photoshop's
colour-book ids) give None: no colour.
"""

from __future__ import annotations

import colorsys

import numpy as np

from inkproof.color import icc

_D50_XY = (0.3457, 0.3585)


def srgb_to_lab_d50(rgb) -> tuple[float, float, float]:
    """sRGB-encoded (3,) in [0, 1] → CIELAB D50 (Bradford adaptation from D65)."""
    from inkproof.color.science import colour_science

    colour = colour_science()

    xyz = colour.RGB_to_XYZ(np.clip(np.asarray(rgb, np.float64), 0.0, 1.0), colour.RGB_COLOURSPACES["sRGB"],
                            illuminant=np.array(_D50_XY), chromatic_adaptation_transform="Bradford",
                            apply_cctf_decoding=True)
    return tuple(float(v) for v in colour.XYZ_to_Lab(xyz, np.array(_D50_XY)))


def hint_lab_d50(space: str, values, press: icc.Profile | None, intent: icc.Intent = "absolute"):
    """CIELAB D50 of one colour of ``space`` (table above), or None when the space is not one of
    them or a CMYK colour comes without a press profile."""
    v = [float(x) for x in values]
    if space == "Lab" and len(v) >= 3:
        return (min(max(v[0], 0.0), 100.0), v[1], v[2])
    if space == "Gray" and v:
        space, v = "CMYK", [0.0, 0.0, 0.0, v[0]]
    if space == "CMYK" and len(v) >= 4 and press is not None:
        cmyk = np.clip(np.asarray(v[:4], np.float32), 0.0, 1.0).reshape(1, 1, 4)
        lab = icc.cmyk_to_lab(cmyk, press, intent=intent).reshape(3)
        return tuple(float(x) for x in lab)
    if space == "HSB" and len(v) >= 3:
        space, v = "RGB", list(colorsys.hsv_to_rgb(v[0] % 1.0, v[1], v[2]))
    if space == "RGB" and len(v) >= 3:
        return srgb_to_lab_d50(v[:3])
    return None
