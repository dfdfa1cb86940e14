"""Webcam frames: one BGR uint8 frame from an image file or a live camera.

This module is inkproof's one door to OpenCV's image reading and video capture (STYLE: one module
per backend). Every frame it returns has the same form, whatever the source:

``frame_bgr``: H×W×3 ``uint8``, OpenCV channel order (blue, green, red), as the sensor delivers it
(not the mirrored "selfie" preview some apps show; see ``tracking.CameraModel.mirrored``).

Conversions at this boundary are explicit, never silent guesses:

=================  ===================================================================
source             becomes
=================  ===================================================================
grey (H×W, H×W×1)  the same value in all three channels
BGRA (H×W×4)       alpha dropped (a webcam frame has no meaningful transparency)
16-bit             8-bit by ``round(v / 257)`` (65535 → 255 exactly, 257·k → k)
anything else      ``InputError`` naming the file and its dtype / shape
=================  ===================================================================

Scene-referred frames (docs/model.md, "Light model") have a second form: ``frame_bgr`` H×W×3
``float32`` linear radiance ≥ 0, B, G, R. :func:`load_frame` returns it for an OpenEXR or
Radiance ``.exr`` / ``.hdr`` file (read through OpenImageIO) and, with ``bracket=True``, for a
camera whose exposure can be set (:func:`capture_bracket`, merged by
``inkproof.gloss.light.merge_bracket``). :func:`display_frame` gives the 8-bit sRGB frame of either
form (the head tracker's input).

Exposure bracketing through OpenCV's capture properties (``CAP_PROP_AUTO_EXPOSURE``,
``CAP_PROP_EXPOSURE``) depends on the backend (OpenCV: "properties are optional and backend /
hardware specific", opencv/opencv#14494, #17019):

============  =================================================================================
V4L2 (Linux)  works on most UVC webcams: ``AUTO_EXPOSURE`` is V4L2's ``exposure_auto`` menu,
              1 = manual, 3 = aperture priority (auto); ``EXPOSURE`` is
              ``exposure_time_absolute`` in 100 µs units (linear). Some drivers take manual
              only after auto was set first (opencv/opencv#9738), so auto is set, then manual.
DSHOW (Win)   ``EXPOSURE`` in log2 seconds (−7 = 1/128 s); setting it turns auto-exposure off;
              turning it back on through ``AUTO_EXPOSURE`` failed before OpenCV 4.7 (#17019,
              fixed by #22635).
MSMF (Win)    ``EXPOSURE`` in log2 seconds, and ``AUTO_EXPOSURE`` restores auto (#17019); the
              driver must expose IAMCameraControl, many do not: then set() returns False.
AVFoundation  no exposure properties in OpenCV's backend: set() returns False.
(macOS)
============  =================================================================================

Anything that refuses (set() False, the value read back not the one set, or frames whose
brightness does not follow the exposure) gives ``None``: the caller falls back to one 8-bit
frame and ``light.recover_frame``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from inkproof.errors import DeviceError, InputError

# Webcams adjust exposure and white balance over their first frames after opening; the very
# first frame is often black or strongly tinted. Grabbing (and discarding) a few before the one we
# keep costs ~0.1–0.3 s at 30 fps and gives a frame that looks like what the viewer sees.
CAMERA_WARMUP_FRAMES = 5

_U16_TO_U8 = 257.0  # 65535 / 255: maps the 16-bit full scale onto the 8-bit one exactly


#: Files read as scene-referred (linear radiance) frames.
HDR_FRAME_SUFFIXES = (".exr", ".hdr")


def load_frame(spec: str, *, bracket: bool = False) -> np.ndarray:
    """One webcam-like frame, from an image file or a camera.

    ``spec``: a path to an image OpenCV can read (PNG, JPEG, TIFF, …) or an ``.exr`` / ``.hdr``
    file, or a camera index written as digits (``"0"``, ``"1"``); a file whose name is only
    digits must be given as ``./0``. ``bracket``: for a camera, try an exposure bracket first.

    Returns ``frame_bgr``: H×W×3 ``uint8`` (0–255, OpenCV BGR order, sensor orientation), or
    H×W×3 ``float32`` linear radiance (an HDR file; a merged bracket).

    Raises ``InputError`` for a missing or unreadable file (message names the file),
    ``DeviceError`` when the camera cannot be opened or delivers no frame.
    """
    spec = str(spec).strip()
    if not spec:
        raise InputError("no frame given: pass an image file or a camera index such as 0")
    if spec.isdigit():
        if bracket:
            shot = capture_bracket(int(spec))
            if shot is not None:
                from inkproof.gloss.light import merge_bracket

                frames, times, reference = shot
                return merge_bracket(frames, times, reference=reference)
        return _grab_camera_frame(int(spec))
    path = Path(spec)
    if path.suffix.lower() in HDR_FRAME_SUFFIXES:
        return _read_hdr_frame(path)
    return _read_image_frame(path)


def display_frame(frame_bgr: np.ndarray) -> np.ndarray:
    """The 8-bit sRGB frame of a frame of either form: uint8 as it is, float32 linear clipped to
    [0, 1] and encoded (IEC 61966-2-1), rounded. Domain: H×W×3 BGR. Range: H×W×3 uint8 BGR."""
    if frame_bgr.dtype == np.uint8:
        return frame_bgr
    x = np.clip(np.asarray(frame_bgr, np.float32), 0, 1)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.rint(encoded * 255).astype(np.uint8)


def _read_hdr_frame(path: Path) -> np.ndarray:
    """An .exr / .hdr file as a scene-referred frame (float32 linear BGR ≥ 0)."""
    from inkproof.io.images import read_image_float

    image = read_image_float(path)  # InputError (one line, naming the file) if unreadable
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] not in (1, 3, 4) or image.size == 0:
        raise InputError(f"HDR frame must be grey, RGB or RGBA, got shape {image.shape}", path=path)
    rgb = np.repeat(image, 3, axis=2) if image.shape[2] == 1 else image[..., :3]
    if not np.isfinite(rgb).all():
        raise InputError("HDR frame contains infinite or NaN values", path=path)
    # negatives: ringing of lossy EXR compression, as for environment maps
    return np.ascontiguousarray(np.maximum(rgb[..., ::-1], 0), dtype=np.float32)


def camera_available(index: int = 0) -> bool:
    """True when camera ``index`` opens and delivers one frame (for ``inkproof doctor``).

    Never raises for a missing camera: that is the answer ``False``.
    """
    with _quiet_opencv():
        capture = cv2.VideoCapture(int(index))
        try:
            if not capture.isOpened():
                return False
            ok, frame = capture.read()
            return bool(ok) and frame is not None and frame.size > 0
        finally:
            capture.release()


def as_frame_bgr(image: np.ndarray, *, source: str | Path = "frame") -> np.ndarray:
    """Normalise an image array as OpenCV returns it to ``frame_bgr`` (H×W×3 uint8).

    Domain: uint8 or uint16, H×W, H×W×1, H×W×3 (BGR) or H×W×4 (BGRA). ``source`` names the
    image in the error message. Returns a new array; the input is not modified.
    Raises ``InputError`` for any other dtype or shape.
    """
    if image.dtype == np.uint16:
        image = np.round(image.astype(np.float32) / _U16_TO_U8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise InputError(f"frame must be 8- or 16-bit, got {image.dtype}", path=source)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return np.ascontiguousarray(image).copy()
    raise InputError(f"frame must be grey, BGR or BGRA, got shape {image.shape}", path=source)


def _read_image_frame(path: Path) -> np.ndarray:
    if not path.exists():
        raise InputError("no such image file", path=path)
    if not path.is_file():
        raise InputError("not a file (expected an image)", path=path)
    # IMREAD_UNCHANGED keeps 16-bit and alpha so that the conversion is ours, not OpenCV's.
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError("not an image OpenCV can read", path=path)
    if image.size == 0:
        raise InputError("image is empty", path=path)
    return as_frame_bgr(image, source=path)


def _grab_camera_frame(index: int) -> np.ndarray:
    with _quiet_opencv():
        capture = cv2.VideoCapture(index)
        try:
            if not capture.isOpened():
                raise DeviceError(
                    f"camera {index} cannot be opened (no such camera, or it is in use); "
                    "give an image file instead"
                )
            frame = None
            for _ in range(CAMERA_WARMUP_FRAMES + 1):
                ok, grabbed = capture.read()
                if ok and grabbed is not None and grabbed.size > 0:
                    frame = grabbed
        finally:
            capture.release()
    if frame is None:
        raise DeviceError(f"camera {index} opened but delivered no frame")
    return as_frame_bgr(frame, source=f"camera {index}")


#: The bracket: the camera's own (auto) exposure and 4 and 8 stops shorter; the shadows come
#: from the first, a lamp up to 8 stops over the clip is recorded by the last.
BRACKET_STOPS = (0.0, -4.0, -8.0)
#: Frames discarded after each exposure change (the sensor applies it a frame or two late).
BRACKET_SETTLE_FRAMES = 3
#: How close the exposure read back must be to the one set (relative, or in log2 units).
BRACKET_READBACK_TOLERANCE = 0.1
#: (manual, auto) values of CAP_PROP_AUTO_EXPOSURE and whether CAP_PROP_EXPOSURE is log2 seconds
#: (True) or a linear time (False), per backend name (module docstring).
_EXPOSURE_CONTROL = {"V4L2": (1.0, 3.0, False), "DSHOW": (0.25, 0.75, True),
                     "MSMF": (0.25, 0.75, True)}


def capture_bracket(index: int, stops=BRACKET_STOPS):
    """Frames of camera ``index`` at its auto exposure × 2^stop, with manual exposure.

    Returns ``(frames_bgr, exposure_times, reference)`` — uint8 BGR frames, times relative to the
    auto exposure (2^stop), and the index of the auto-exposed one — or ``None`` where the
    backend or camera refuses manual exposure (module docstring); auto-exposure is restored
    either way. Raises ``DeviceError`` when the camera cannot be opened at all.
    """
    with _quiet_opencv():
        capture = cv2.VideoCapture(int(index))
        try:
            if not capture.isOpened():
                raise DeviceError(f"camera {index} cannot be opened (no such camera, or it is in "
                                  "use); give an image file instead")
            control = _EXPOSURE_CONTROL.get(capture.getBackendName())
            if control is None:
                return None
            manual, auto, log2_seconds = control
            for _ in range(CAMERA_WARMUP_FRAMES):
                capture.read()
            base = float(capture.get(cv2.CAP_PROP_EXPOSURE))
            if not math.isfinite(base) or (not log2_seconds and base <= 0):
                return None
            try:
                capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, auto)
                if not capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, manual):
                    return None
                frames, times = [], []
                for stop in stops:
                    value = base + stop if log2_seconds else base * 2.0 ** stop
                    if not capture.set(cv2.CAP_PROP_EXPOSURE, value):
                        return None
                    frame = None
                    for _ in range(BRACKET_SETTLE_FRAMES + 1):
                        ok, grabbed = capture.read()
                        frame = grabbed if ok and grabbed is not None and grabbed.size else frame
                    got = float(capture.get(cv2.CAP_PROP_EXPOSURE))
                    off = abs(got - value) if log2_seconds else abs(got / value - 1)
                    if frame is None or not off <= BRACKET_READBACK_TOLERANCE:
                        return None
                    frames.append(as_frame_bgr(frame, source=f"camera {index}"))
                    times.append(2.0 ** stop)
            finally:
                capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, auto)
        finally:
            capture.release()
    return _checked_bracket(frames, times)


def _checked_bracket(frames, times):
    """The bracket sorted by time if its frames get brighter with time (a camera that accepted
    the settings but ignored them fails this), else None."""
    order = np.argsort(times)
    frames = [frames[i] for i in order]
    times = [float(times[i]) for i in order]
    means = [float(f.mean()) for f in frames]
    if any(b <= a for a, b in zip(means, means[1:])):
        return None
    return frames, np.array(times, np.float32), int(np.argmax(times))


@contextmanager
def _quiet_opencv() -> Iterator[None]:
    """Silence OpenCV's own stderr warnings ("can't open camera by index") for one call; our
    error message says it better. Restores the previous log level afterwards."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)
