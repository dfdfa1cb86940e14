"""Image files through OpenImageIO — the one module that imports it.

Reading: :func:`read_image_float` returns any image OpenImageIO can open (EXR, Radiance HDR, TIFF,
PNG, JPEG, …) as an H×W×C float32 array of the values *as stored*: HDR formats give linear
radiance; integer formats are scaled to [0, 1] by OpenImageIO but keep their encoding (an 8-bit
sRGB PNG stays sRGB-encoded — decoding is the caller's explicit step). Every failure a user can
cause (missing file, not an image, truncated data) becomes one :class:`~inkproof.errors.InputError`
line that names the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inkproof.errors import DeviceError, InputError, one_line

#: Largest image read, in pixels (width × height of the data window): 4096 × 4096 = 16.7 Mpx, e.g. a
#: 5792 × 2896 equirect map — far more than a cube face needs (the map is box-filtered to 4n × 2n
#: for faces of n ≤ 512 texels). Checked from the header before any pixel is decoded: a small
#: compressed EXR can declare 16384 × 8192 and decode into gigabytes.
MAX_IMAGE_PIXELS = 4096 * 4096


def _oiio():
    """OpenImageIO, imported lazily: the core imports without it; reading says how to fix it."""
    try:
        import OpenImageIO as oiio
    except ImportError as error:  # pragma: no cover - the package depends on it
        raise DeviceError(f"OpenImageIO is not installed ({error}); "
                          "pip install openimageio") from None
    return oiio


def _one_line(text: str) -> str:
    return one_line(text) or "unknown error"


def _open_input(path: Path):
    """(OpenImageIO, an open ImageInput of ``path``); InputError naming the file when it cannot open."""
    oiio = _oiio()
    image_input = oiio.ImageInput.open(str(path))
    if image_input is None:
        raise InputError(f"cannot open image: {_one_line(oiio.geterror())}", path)
    return oiio, image_input


def read_image_float(path: str | Path, *, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Read the first subimage of an image file as float32, values as stored.

    ========== ============================================================================
    Domain     ``path``: any file OpenImageIO reads (EXR, HDR, TIFF, PNG, JPEG, …)
    Range      H×W×C float32, C = the file's channel count (1 for grey, 3 RGB, 4 RGBA…),
               channels in file order; HDR/EXR: linear radiance, unbounded (may contain
               small negatives from lossy compression); integer formats: [0, 1], encoded
    ========== ============================================================================

    Reference: OpenImageIO ``ImageInput.read_image`` with ``format=FLOAT``.

    Raises :class:`~inkproof.errors.InputError` (one line, naming the file) when the file is
    missing, is not a readable image, declares more than ``max_pixels`` pixels or 4 ×
    ``max_pixels`` samples (pixels × channels; read from its header: nothing is decoded then), or
    its pixel data cannot be read.
    """
    path = Path(path)
    if not path.exists():
        raise InputError("image file not found", path)
    if not path.is_file():
        raise InputError("not a file (expected an image)", path)
    oiio, image_input = _open_input(path)
    try:
        spec = image_input.spec()
        pixels = spec.width * spec.height * max(spec.depth, 1)
        if pixels > max_pixels:
            raise InputError(f"image is {spec.width}×{spec.height} px, larger than the {max_pixels} px limit", path)
        if pixels * spec.nchannels > 4 * max_pixels:  # e.g. an EXR of many layers
            raise InputError(f"image has {spec.nchannels} channels of {spec.width}×{spec.height} px, more than "
                             f"{4 * max_pixels} samples in all", path)
        pixels = image_input.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        if pixels is None:
            raise InputError(f"cannot read pixels: {_one_line(image_input.geterror())}", path)
    finally:
        image_input.close()
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.size == 0:
        raise InputError("image has no pixels", path)
    return np.ascontiguousarray(pixels.reshape(spec.height, spec.width, spec.nchannels))


def image_metadata(path: str | Path) -> dict:
    """What a job reader needs from an image file's header, read by OpenImageIO: ``dpi`` (x, y) dots
    per inch from XResolution/YResolution and ResolutionUnit (``cm`` converted; None when the file
    has no absolute resolution) and ``icc_profile`` (the embedded profile's bytes, or None).
    Raises :class:`~inkproof.errors.InputError` naming the file when it cannot be opened."""
    path = Path(path)
    _, image_input = _open_input(path)
    try:
        spec = image_input.spec()
        icc = spec.getattribute("ICCProfile")
        x, y = spec.getattribute("XResolution"), spec.getattribute("YResolution")
        unit = str(spec.getattribute("ResolutionUnit") or "").lower()
    finally:
        image_input.close()
    scale = {"in": 1.0, "inch": 1.0, "cm": 2.54}.get(unit)
    dpi = None
    if scale is not None and isinstance(x, (int, float)) and 0 < x <= 100_000:
        y = y if isinstance(y, (int, float)) and 0 < y <= 100_000 else x
        dpi = (float(x) * scale, float(y) * scale)
    return {"dpi": dpi, "icc_profile": None if icc is None else bytes(np.asarray(icc, np.uint8))}
