"""Scene-referred light from a webcam: bracketed exposures merged, or the clipped light of one
8-bit frame recovered (docs/model.md, "Light model").

An 8-bit webcam frame is display-referred: its auto-exposure puts the room's mean near middle
grey and everything more than ~2.5 stops above it (lamps, windows, softboxes) is clipped at code
255, so the reflection of a lamp is no brighter than a white wall. Wucharz & Loviscach 2010 add a
separate light at the brightest block for this reason. Two ways back to scene-referred radiance:

* :func:`merge_bracket` — several frames at known exposure times merged into one radiance map
  by OpenCV's Debevec & Malik 1997 calibration and merge (``cv2.createCalibrateDebevec``,
  ``cv2.createMergeDebevec``), scaled so that the reference frame's well-exposed pixels keep
  their sRGB-decoded values (the environment's scale stays "the webcam frame's").
* :func:`estimate_clipped_light` + :func:`recover_frame` — one 8-bit frame: the dominant clipped
  region is reinstated as an area light: its pixels are multiplied by a gain estimated from the
  region's size and the falloff of the frame around it (the estimator below).

Both return float32 linear BGR frames, which ``environment.environment_from_frame`` accepts like
an 8-bit one; the brightest block then is the reinstated light, and the split sum (which counts
the light once, as part of the environment) reflects it at its recovered radiance.

The single-frame estimator (lengths in frame pixels, values linear sRGB-decoded):

1. **Fully clipped weight** w = smoothstep(``CLIP_START``, ``CLIP_FULL``, min(R, G, B)): 0 up to
   linear 0.85 (code 237), 1 from 0.95 (code 249). The *smallest* channel: a pixel with one or
   two clipped channels still says what colour it is and is at most a little over the clip (a
   blue sky, a lit curtain); only a pixel clipped in all three has lost its radiance. Soft, so
   that noise and JPEG ringing around code 255 change the result continuously.
2. **The light**: the light-grid block with the most fully clipped weight (the paper's brightest
   block, on what clipped), and the connected region of w > ½ that overlaps it most; its box,
   grown by ``RING_PX``, is the light's area.
3. **Falloff**: the mean log2 of the brightest channel in the 1-px rings 1 … ``RING_PX`` outside
   the region (distance transform), fitted by a line: s stops lost per pixel outwards (0 if flat
   or rising). A bulb's glow falls steeply (measured 0.31 stop/px), a softbox's rim less (0.07),
   a white wall's surround hardly at all.
4. **Radiance**: the falloff continued inwards: a clipped pixel at distance d from the region's
   edge is taken to be 2^min(s·d, MAX_STOPS) over the clip; the region's gain g is the mean of
   that over its pixels (its size enters through d). The recovered frame is the decode times
   1 + (g − 1)·w inside the box (:func:`recover_frame`, pointwise given g and the box, so the
   viewer's shader does the same with two uniforms).

The frame's exposure enters as the clip level itself: mean-metered auto-exposure puts the clip
about 2.5 stops over the room's mean, and the estimate is relative to it (like every radiance of
a webcam environment), capped at ``MAX_STOPS`` over it.

Failure cases (docs/model.md, "Light model"): a white wall in full light is clipped in all
channels like a lamp, but its surround falls off little, so it gains little (and the gain it
gets is the error); a blown-out frame has no unclipped ring around its clipped region, so no
falloff is measured and the gain stays 1 (nothing to measure it from); no light in view, or a
black frame: nothing is fully clipped, the gain is 1 and the frame is its plain decode. Every
result is finite; the gain follows the frame continuously except where the dominant region
changes, which :class:`ClippedLightTracker` steadies over a stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from inkproof.errors import InputError
from inkproof.gloss.environment import frame_to_rgb_linear  # noqa: F401  (re-exported)

CLIP_START = 0.85   # linear: code 237 of sRGB; below it a channel is not clipped at all
CLIP_FULL = 0.95    # linear: code 249; from here on fully clipped (JPEG rings a few codes)
RING_PX = 4         # the falloff is measured over this many 1-px rings around the light
MAX_STOPS = 8.0     # never more than 2^8 over the clip level (a bare bulb is ~ 6–10 stops)
LIGHT_GRID = (16, 12)  # as environment_from_frame's light grid


@dataclass(frozen=True)
class ClippedLight:
    """The dominant clipped light of one frame, as the estimator sees it.

    ``gain``: factor ≥ 1 on the fully clipped pixels of the light's box (1: nothing to recover);
    ``box_px``: (x0, y0, x1, y1) the light's region in frame pixels (x1, y1 exclusive), its
    connected component grown by ``RING_PX``; ``clipped_px``: its fully clipped pixels;
    ``falloff_stops_per_px``: the fitted falloff s outside it (0: flat or rising).
    """

    gain: float
    box_px: tuple[int, int, int, int]
    clipped_px: int
    falloff_stops_per_px: float

    @property
    def stops(self) -> float:
        return math.log2(self.gain)


NO_LIGHT = ClippedLight(1.0, (0, 0, 0, 0), 0, 0.0)


def clipped_weight(v_linear: np.ndarray) -> np.ndarray:
    """Soft clipped weight of linear values: smoothstep from ``CLIP_START`` to ``CLIP_FULL``.

    Domain: any float array (linear, display-referred [0, 1]). Range: same shape, float32 in
    [0, 1]; 0 at or below CLIP_START, 1 at or above CLIP_FULL.
    """
    x = np.clip((np.asarray(v_linear, np.float32) - CLIP_START) / (CLIP_FULL - CLIP_START), 0, 1)
    return x * x * (3 - 2 * x)


def _linear_bgr_u8(frame_bgr: np.ndarray) -> np.ndarray:
    from inkproof.gloss.environment import _check_frame, _decoded_bgr

    _check_frame(frame_bgr)
    if frame_bgr.dtype != np.uint8:
        raise InputError(f"clipped-light recovery needs an 8-bit frame, got {frame_bgr.dtype}")
    return _decoded_bgr(frame_bgr)


def estimate_clipped_light(frame_bgr: np.ndarray, *, light_grid=LIGHT_GRID) -> ClippedLight:
    """The dominant clipped light of an 8-bit webcam frame (module docstring, steps 1–4).

    Domain: ``frame_bgr`` H×W×3 uint8 sRGB BGR. Range: :class:`ClippedLight`, always finite,
    gain in [1, 2^MAX_STOPS]; :data:`NO_LIGHT` (gain 1) when no pixel is fully clipped.
    """
    linear = _linear_bgr_u8(frame_bgr)
    height, width = linear.shape[:2]
    full = clipped_weight(linear.min(axis=2))
    mask = (full > 0.5).astype(np.uint8)
    if not mask.any():
        return NO_LIGHT
    # the brightest block: most fully clipped weight (the paper's block, on what clipped)
    cols, rows = light_grid
    blocks = cv2.resize(full, (cols, rows), interpolation=cv2.INTER_AREA).reshape(rows, cols)
    r, c = np.unravel_index(int(np.argmax(blocks)), blocks.shape)
    y0, y1 = int(r * height / rows), max(int(math.ceil((r + 1) * height / rows)), 1)
    x0, x1 = int(c * width / cols), max(int(math.ceil((c + 1) * width / cols)), 1)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    inside = np.bincount(labels[y0:y1, x0:x1].ravel(), minlength=count)
    inside[0] = 0
    k = int(np.argmax(inside))
    bx, by, bw, bh = (int(v) for v in stats[k, :4])
    box = (max(bx - RING_PX, 0), max(by - RING_PX, 0),
           min(bx + bw + RING_PX, width), min(by + bh + RING_PX, height))
    component = (labels[box[1]:box[3], box[0]:box[2]] == k).astype(np.uint8)
    d_in = cv2.distanceTransform(component, cv2.DIST_L2, 5)
    d_out = cv2.distanceTransform(1 - component, cv2.DIST_L2, 5)
    log_v = np.log2(np.maximum(linear[box[1]:box[3], box[0]:box[2]].max(axis=2), 1 / 4096))
    ring = np.minimum(np.ceil(d_out), RING_PX + 1).astype(np.int64)  # 1 … RING_PX, 0 inside
    sums = np.bincount(ring.ravel(), log_v.ravel(), minlength=RING_PX + 2)[1:RING_PX + 1]
    counts = np.bincount(ring.ravel(), minlength=RING_PX + 2)[1:RING_PX + 1]
    have = counts > 0
    slope = 0.0
    if have.sum() >= 2:
        d = np.arange(1, RING_PX + 1, dtype=np.float64)[have]
        means = sums[have] / counts[have]
        slope = max(-float(np.polyfit(d, means, 1)[0]), 0.0)  # stops lost per px outwards
    stops = np.minimum(slope * d_in[component > 0], MAX_STOPS)
    gain = float(np.mean(np.exp2(stops))) if stops.size else 1.0
    return ClippedLight(gain, box, int(component.sum()), slope)


def recover_frame(frame_bgr: np.ndarray, light: ClippedLight | None = None) -> np.ndarray:
    """The 8-bit frame as scene-referred radiance: the clipped light reinstated.

    Domain: ``frame_bgr`` H×W×3 uint8 sRGB BGR; ``light`` from :func:`estimate_clipped_light`
    (of this frame, or steadied over a stream), None: estimated here. Range: H×W×3 float32
    linear BGR ≥ 0: the sRGB decode, times 1 + (gain − 1) · w inside the light's box, w the
    clipped weight of the pixel's smallest channel (a pointwise rule: the viewer's shader
    applies the same one with the box and gain as uniforms).
    """
    linear = _linear_bgr_u8(frame_bgr)
    light = estimate_clipped_light(frame_bgr) if light is None else light
    out = np.array(linear, np.float32)
    x0, y0, x1, y1 = light.box_px
    if light.gain > 1 and x1 > x0 and y1 > y0:
        region = out[y0:y1, x0:x1]
        w = clipped_weight(region.min(axis=2))
        region *= (1 + np.float32(light.gain - 1) * w)[..., None]
    return out


# ----------------------------------------------------------------------------------------------
# Exposure bracketing
# ----------------------------------------------------------------------------------------------

#: Reference-frame codes whose sRGB decode anchors the merged radiance's scale: well exposed,
#: away from noise at the bottom and the shoulder at the top.
ANCHOR_CODES = (40, 200)
#: Reference-frame codes (brightest channel) over which the result goes from the reference
#: frame's own decode to the merged radiance (smoothstep): its shoulder, up to the clip.
SHOULDER_CODES = (200, 245)


def srgb_response() -> np.ndarray:
    """The camera response inkproof assumes for a webcam (IEC 61966-2-1 decoding) in the form
    OpenCV's merges take: (256, 1, 3) float32 relative exposure per code; code 0 is floored at
    half of code 1's value (its logarithm must be finite; Debevec's hat weight is 0 there)."""
    table = frame_to_rgb_linear(np.arange(256, dtype=np.uint8).reshape(1, 256, 1).repeat(3, 2))[0]
    table = np.maximum(table, table[1] / 2)
    return np.ascontiguousarray(table.reshape(256, 1, 3), dtype=np.float32)


def merge_bracket(frames_bgr, exposure_times, *, reference: int | None = None,
                  calibrate: bool = False) -> np.ndarray:
    """One scene-referred frame from 8-bit frames of the same view at different exposures.

    ============ =========================================================================
    Domain       ``frames_bgr``: ≥ 2 H×W×3 uint8 BGR frames of one view; ``exposure_times``:
                 one time > 0 per frame (any unit; only ratios matter); ``reference``:
                 the frame whose scale the result keeps (default: the middle one by time)
    Range        H×W×3 float32 linear BGR ≥ 0, finite
    ============ =========================================================================

    The frames are merged by ``cv2.createMergeDebevec`` (Debevec & Malik 1997: per pixel the
    hat-weighted mean of ln f⁻¹(Z) − ln Δt) with the camera response f: by default sRGB
    (:func:`srgb_response`, what inkproof assumes of every webcam frame), or with ``calibrate``
    the response recovered from the frames themselves (``cv2.createCalibrateDebevec``; measured
    on the virtual webcam: ±15–20 % per tone against the true response from 3 noisy JPEG
    frames, against ±2 % with the known one). The merge is scaled by the median ratio, over
    the reference frame's pixels with codes in ``ANCHOR_CODES`` on every channel, of their sRGB
    decode to the merged value; then the reference frame's own decode is kept below its
    shoulder (``SHOULDER_CODES``) and the scaled merge takes over towards its clip: where the
    reference frame is well exposed the result equals it, and above its clip it goes on.
    """
    frames = [np.ascontiguousarray(f) for f in frames_bgr]
    times = np.asarray(exposure_times, np.float32).reshape(-1)
    if len(frames) < 2 or len(frames) != times.size:
        raise InputError(f"a bracket needs ≥ 2 frames and one exposure time each, got "
                         f"{len(frames)} frames and {times.size} times")
    if not (np.isfinite(times).all() and (times > 0).all()):
        raise InputError(f"exposure times must be finite and > 0, got {times.tolist()}")
    shape = frames[0].shape
    for f in frames:
        if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3 or f.shape != shape:
            raise InputError(f"bracket frames must be H×W×3 uint8 of one size, got "
                             f"{f.dtype} {f.shape} beside {shape}")
    ref = int(np.argsort(times)[len(times) // 2]) if reference is None else int(reference)
    response = cv2.createCalibrateDebevec().process(frames, times) if calibrate \
        else srgb_response()
    merged = cv2.createMergeDebevec().process(frames, times, response)
    merged = np.nan_to_num(np.asarray(merged, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    merged = np.maximum(merged, 0)
    lo, hi = ANCHOR_CODES
    good = ((frames[ref] >= lo) & (frames[ref] <= hi)).all(axis=2) & (merged > 0).all(axis=2)
    if not good.any():
        raise InputError("the bracket's reference frame has no well-exposed pixel to scale by")
    decoded = _linear_bgr_u8(frames[ref])
    scale = float(np.median(decoded[good] / merged[good]))
    # Below its shoulder the reference frame is kept as it is: Debevec's hat weights do not know
    # the noise, so a frame 8 stops down, whose shadows are read noise at codes 1–5, lifts the
    # merged shadows many times over (measured: 15× at the median below linear 0.01). From code
    # SHOULDER_CODES[0] to [1] of the reference's brightest channel the merge takes over.
    lo, hi = SHOULDER_CODES
    t = np.clip((frames[ref].max(axis=2).astype(np.float32) - lo) / (hi - lo), 0, 1)[..., None]
    t = t * t * (3 - 2 * t)
    return (decoded + t * (merged * np.float32(scale) - decoded)).astype(np.float32)
