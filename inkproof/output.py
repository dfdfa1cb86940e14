"""Encode and write proofs: PNG (8/16 bit) or TIFF (8/16 bit) with the display ICC profile embedded
and the render settings as JSON in the file's metadata (PNG text chunk ``inkproof:settings``, TIFF
ImageDescription). Files are written to a temporary name beside the target and renamed, so a failed
write never leaves a partial file."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from inkproof.errors import OutputError

SETTINGS_KEY = "inkproof:settings"
FORMATS = {".png": "png", ".tif": "tiff", ".tiff": "tiff"}
ANIMATION_FORMATS = {".png": "apng", ".gif": "gif", ".mp4": "mp4"}


def quantize(rgb_encoded: np.ndarray, bits: int) -> np.ndarray:
    """Display-encoded [0, 1] float → uint8 (bits=8) or uint16 (bits=16), round to nearest."""
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits}")
    top = 255.0 if bits == 8 else 65535.0
    q = np.rint(np.clip(rgb_encoded, 0.0, 1.0) * top)
    return q.astype(np.uint8 if bits == 8 else np.uint16)


def check_writable(path: str | Path, formats=FORMATS) -> Path:
    """Fail early (before any rendering) if ``path`` cannot be written: unknown extension or folder."""
    path = Path(path)
    if path.suffix.lower() not in formats:
        raise OutputError(f"unknown output format {path.suffix or '(none)'!r}; use "
                          f"{', '.join(sorted(formats))}", path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError("output folder does not exist", path)
    if not os.access(parent, os.W_OK):
        raise OutputError("output folder is not writable", path)
    if path.is_dir():
        raise OutputError("output path is a folder", path)
    return path


#: zlib level of PNG proofs (1 = fastest; OpenImageIO's default is 6) and the libpng row filter
#: set (16 = PNG_FILTER_SUB alone, as OpenImageIO passes it to png_set_filter).
PNG_COMPRESSION_LEVEL = 1
PNG_FILTER = 16


def image_spec(oiio, w: int, h: int, bits: int, icc_profile: bytes, settings: dict, kind: str, dpi):
    """The OpenImageIO spec of a proof: RGB 8/16 bit, the display ICC profile, the settings as JSON
    (PNG text chunk or TIFF ImageDescription), dpi. Shared by whole-page and banded writers."""
    spec = oiio.ImageSpec(w, h, 3, oiio.UINT8 if bits == 8 else oiio.UINT16)
    spec.attribute("ICCProfile", oiio.TypeDesc(f"uint8[{len(icc_profile)}]"), np.frombuffer(icc_profile, np.uint8))
    spec.attribute("oiio:ColorSpace", "unknown")  # the ICC profile says it: no sRGB/gAMA chunks
    text = json.dumps(settings, sort_keys=True, default=str)
    spec.attribute("Software", f"inkproof {settings.get('inkproof', '')}".strip())
    if kind == "png":
        spec.attribute(SETTINGS_KEY, text)
        # zlib level 1 with one fixed row filter instead of OpenImageIO's level 6 and adaptive
        # filtering: an A4 300 dpi proof encodes 2.4× faster (1.30 → 0.54 s, measured here) for a
        # 6 % larger file; at B1 the encode was most of the proof's time (benchmarks/jobs_throughput).
        spec.attribute("png:compressionLevel", PNG_COMPRESSION_LEVEL)
        spec.attribute("png:filter", PNG_FILTER)
    else:
        spec.attribute("ImageDescription", text)
        spec.attribute("compression", "zip")
    if dpi is not None:
        spec.attribute("XResolution", float(dpi[0]))
        spec.attribute("YResolution", float(dpi[1]))
        spec.attribute("ResolutionUnit", "inch")
    return spec


def write_image(path: str | Path, rgb_encoded: np.ndarray, *, icc_profile: bytes, settings: dict,
                bits: int = 8, dpi: tuple[float, float] | None = None) -> Path:
    """Write an H×W×3 display-encoded [0, 1] image atomically; returns the path."""
    import OpenImageIO as oiio

    path = check_writable(path)
    pixels = quantize(rgb_encoded, bits)
    h, w = pixels.shape[:2]
    spec = image_spec(oiio, w, h, bits, icc_profile, settings, FORMATS[path.suffix.lower()], dpi)

    def write(tmp):
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise OutputError(f"cannot write image ({oiio.geterror() or 'no writer'})", path)
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise OutputError(f"cannot write image ({oiio.geterror()})", path)

    return atomic_write(path, write)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> Path:
    """Run ``write(tmp_path)`` then rename onto ``path``; nothing is left behind on failure."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent or ".")
        os.close(fd)
    except OSError as e:
        raise OutputError(f"output folder is not writable ({e.strerror})", path) from None
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a proof is an ordinary file
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(f"cannot write ({e.strerror or e})", path) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_animation(path: str | Path, frames: list[np.ndarray], *, icc_profile: bytes, settings: dict,
                    fps: float = 12.0) -> Path:
    """Write display-encoded [0, 1] frames as an animated PNG (with the ICC profile and settings), a GIF
    (256 colours, for e-mail and chat) or an MP4 (OpenCV VideoWriter, mp4v; video carries no ICC profile,
    its frames are display-encoded for the display named in the settings). Atomic."""
    path = check_writable(path, ANIMATION_FORMATS)
    kind = ANIMATION_FORMATS[path.suffix.lower()]
    images = [quantize(f, 8) for f in frames]
    duration_ms = int(round(1000.0 / fps))

    def write(tmp):
        if kind in ("apng", "gif"):
            from PIL import Image, PngImagePlugin
            pil = [Image.fromarray(im, "RGB") for im in images]
            extra = {}
            if kind == "apng":
                info = PngImagePlugin.PngInfo()
                info.add_text(SETTINGS_KEY, json.dumps(settings, sort_keys=True, default=str))
                extra = {"pnginfo": info, "icc_profile": icc_profile, "format": "PNG"}
            else:
                extra = {"format": "GIF", "optimize": False}
            pil[0].save(tmp, save_all=True, append_images=pil[1:], duration=duration_ms, loop=0, **extra)
        else:
            import cv2
            h, w = images[0].shape[:2]
            writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w - w % 2, h - h % 2))
            if not writer.isOpened():
                raise OSError("OpenCV has no MP4 encoder here")
            for im in images:
                writer.write(np.ascontiguousarray(im[: h - h % 2, : w - w % 2, ::-1]))
            writer.release()
            if os.path.getsize(tmp) == 0:
                raise OSError("the MP4 encoder wrote nothing")

    return atomic_write(path, write)


def read_settings(path: str | Path) -> dict:
    """The render settings recorded in a proof written by ``write_image``."""
    from PIL import Image

    with Image.open(path) as im:
        text = im.info.get(SETTINGS_KEY) if im.format == "PNG" else im.tag_v2.get(270)
    if text is None:
        raise OutputError("no inkproof settings in this file", path)
    return json.loads(text)
