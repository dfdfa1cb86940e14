"""RGB jobs (an RGB TIFF, PNG, JPEG or PSD): converted to the press, as a prepress RIP does.

A print job in RGB is not printable as it is: a RIP (or Acrobat's "Convert Colors", Photoshop's
"Convert to Profile") converts it to the press's CMYK through the image's embedded ICC profile —
sRGB when it has none (IEC 61966-2-1; the assumption is noted) — and prints that CMYK. ``rgb_job``
does the same with LittleCMS (``inkproof.color.icc.rgb_to_press_cmyk``: relative colorimetric with
black-point compensation, the default of Adobe's prepress colour settings), so an RGB job is
proofed exactly as its converted CMYK would be, and the proof's notes say so. The press profile is
the proof's ``--press`` (FOGRA39 by default; ``embedded``/``intent`` have no CMYK profile to give
here and fall back to FOGRA39, with a note). An RGB job has no spot plates.

Readers: ``read_rgb_image`` (PNG, JPEG, and RGB TIFFs through OpenImageIO, with the embedded
profile OpenImageIO reports as ``ICCProfile``); ``inkproof.io.psd`` hands RGB documents here too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inkproof.errors import InputError
from inkproof.job import PROCESS_INKS, Job, Separation

__all__ = ["RGB_NOTE", "RGB_SUFFIXES", "read_rgb_image", "rgb_job"]

#: How the note of a converted RGB job starts (preflight flags it, the proof records it).
RGB_NOTE = "RGB job: "
#: Files read as RGB images (besides RGB TIFFs and PSDs, which are recognised by content).
RGB_SUFFIXES = (".png", ".jpg", ".jpeg")
_DEFAULT_PRESS = "FOGRA39"


def rgb_job(rgb_encoded: np.ndarray, dpi: tuple[float, float], source: Path, icc_profile: bytes | None,
            icc_description: str | None, *, notes: list[str] | tuple[str, ...] = (),
            press: str | None = None) -> Job:
    """An RGB image → a CMYK ``Job`` converted to the press ``press`` (a ``--press`` value; None or
    ``embedded``/``intent``: FOGRA39) through ``icc_profile`` (None, or not an RGB profile: sRGB).

    ``rgb_encoded``: H×W×3 float32 in [0, 1], as stored (the profile's encoding). Range: a Job with
    Cyan, Magenta, Yellow, Black coverage in [0, 1] (LittleCMS at 8 bits per channel), no
    ``icc_profile`` (the press profile is the proof's own), notes saying what was converted how.
    """
    from inkproof.color import icc

    notes = list(notes)
    spec = press if press not in (None, "embedded", "intent") else _DEFAULT_PRESS
    if press in ("embedded", "intent"):
        notes.append(f"--press {press}: an RGB job carries no CMYK profile; converted to {_DEFAULT_PRESS}")
    target = icc.press_profile(spec)
    source_profile = icc_profile
    if icc_profile is not None and icc.profile_space(icc_profile) != "RGB":
        space = icc.profile_space(icc_profile) or "unreadable"
        notes.append(f"embedded ICC profile is {space}, not RGB: ignored, the image is taken as sRGB")
        source_profile, icc_description = None, None
    origin = f"its embedded profile {icc_description!r}" if source_profile is not None else \
        "sRGB (no embedded profile: assumed)"
    try:
        cmyk = icc.rgb_to_press_cmyk(rgb_encoded, target, source_profile=source_profile)
    except InputError:
        raise
    except Exception as e:  # ProfileError from a damaged embedded profile: name the job
        from inkproof.errors import ProfileError
        if isinstance(e, ProfileError):
            raise ProfileError(str(e), source) from None
        raise
    notes.insert(0, f"{RGB_NOTE}converted to the press ({target.name}) from {origin}, "
                    f"{icc.RGB_TO_PRESS_INTENT}, as a RIP would; proofed as that CMYK")
    seps = tuple(Separation(ink, np.ascontiguousarray(cmyk[..., i])) for i, ink in enumerate(PROCESS_INKS))
    return Job(seps, dpi, source, None, None, tuple(notes))


def read_rgb_image(path: str | Path, *, press: str | None = None) -> Job:
    """Read an RGB (or grey) image file — PNG, JPEG, an RGB TIFF — and convert it with ``rgb_job``.

    Alpha is dropped (a print has no transparency: noted); grey images are taken as RGB with equal
    channels (noted). dpi from the file's resolution (OpenImageIO's ``XResolution`` in
    ``ResolutionUnit``), 300 with a note when there is none. Raises ``InputError`` (one line, naming the
    file) for a file OpenImageIO cannot read.
    """
    from inkproof.io.images import image_metadata, read_image_float

    path = Path(path)
    rgb = read_image_float(path, max_pixels=_max_pixels())
    meta = image_metadata(path)
    notes: list[str] = []
    channels = rgb.shape[2]
    if channels in (2, 4):
        notes.append("alpha channel dropped (a print has no transparency)")
    if channels < 3:
        notes.append("grey image: printed through the RGB conversion (equal R, G, B)")
        rgb = np.repeat(rgb[..., :1], 3, axis=2)
    rgb = np.ascontiguousarray(np.clip(rgb[..., :3], 0.0, 1.0), dtype=np.float32)
    dpi = meta["dpi"]
    if dpi is None:
        from inkproof.io.tiff import DEFAULT_DPI
        notes.append(f"no resolution in the file: assumed {DEFAULT_DPI:g} dpi")
        dpi = (DEFAULT_DPI, DEFAULT_DPI)
    icc_profile = meta["icc_profile"]
    description = None
    if icc_profile is not None:
        from inkproof.color.icc import profile_description
        description = profile_description(icc_profile)
    return rgb_job(rgb, dpi, path, icc_profile, description, notes=notes, press=press)


def _max_pixels() -> int:
    from inkproof.io.tiff import MAX_PIXELS
    return MAX_PIXELS
