// The webcam: open it, and post small frames of it to the server for head and light tracking.
//
// Frames never leave the machine: they go to the local server (127.0.0.1) only, which decodes
// them in memory. At most one frame is in flight: a frame that comes while the previous one is
// still being answered is dropped, never queued, so the eye is never older than one round trip.

import { request } from './api.js';

/**
 * What to ask the camera for: the scene's capture mode (the server picks the smallest 4:3 mode that
 * gives each cube texel ≥ 4×4 frame pixels, layers.capture_size, at the paper's 15 fps). `ideal`
 * constraints: a camera without that mode gives its nearest; 'crop-and-scale' lets the browser
 * scale a bigger mode down before the page uploads it (the upload is the live view's largest cost).
 */
export function cameraConstraints(camera) {
  return {
    video: {
      width: { ideal: camera.capture_width ?? 640 },
      height: { ideal: camera.capture_height ?? 480 },
      frameRate: { ideal: camera.capture_fps ?? 15 },
      resizeMode: 'crop-and-scale',
    },
    audio: false,
  };
}
// Without requestVideoFrameCallback the frames are polled at the tracker's nominal rate.
export const FALLBACK_POLL_MS = 1000 / 15;
// JPEG quality of the posted frames: the Haar cascade and the light finder run on grey blocks,
// and 0.85 keeps a 320×240 frame near 12 kB.
export const FRAME_JPEG_QUALITY = 0.85;

/** Why the camera could not be opened, in words for the notice. */
export function cameraFailure(error) {
  const name = error?.name ?? '';
  if (name === 'NotAllowedError' || name === 'SecurityError' || name === 'PermissionDeniedError') {
    return { state: 'denied', reason: 'permission denied' };
  }
  if (name === 'NotFoundError' || name === 'DevicesNotFoundError' || name === 'OverconstrainedError') {
    return { state: 'unavailable', reason: 'no camera found' };
  }
  if (name === 'NotReadableError' || name === 'TrackStartError') {
    return { state: 'unavailable', reason: 'camera in use by another program' };
  }
  return { state: 'unavailable', reason: error?.message || String(error) };
}

/**
 * Open the webcam into `video`. Resolves to the MediaStream; rejects with {state, reason}
 * (cameraFailure) when there is no getUserMedia, no camera, or no permission.
 */
export async function openCamera(video, camera = {}) {
  if (!navigator.mediaDevices?.getUserMedia) {
    throw { state: 'unavailable', reason: 'this browser has no camera access (getUserMedia) here' };
  }
  let stream;
  try {
    stream = await navigator.mediaDevices.getUserMedia(cameraConstraints(camera));
  } catch (error) {
    throw cameraFailure(error);
  }
  video.muted = true;
  video.playsInline = true;
  video.srcObject = stream;
  try {
    await video.play();
  } catch (error) {
    stream.getTracks().forEach((t) => t.stop());
    throw cameraFailure(error);
  }
  return stream;
}

/**
 * Calls onFrame(captureTimeMs) for every new video frame (requestVideoFrameCallback where there
 * is one: its metadata.captureTime when the browser gives it, else the frame's presentation
 * time; otherwise a FALLBACK_POLL_MS timer with performance.now()). Times are on the page clock
 * (performance.now). Returns a function that stops it.
 */
export function everyVideoFrame(video, onFrame) {
  let stopped = false;
  if ('requestVideoFrameCallback' in HTMLVideoElement.prototype) {
    let handle = 0;
    const tick = (now, meta) => {
      if (stopped) return;
      onFrame(meta.captureTime ?? meta.presentationTime ?? now);
      handle = video.requestVideoFrameCallback(tick);
    };
    handle = video.requestVideoFrameCallback(tick);
    return () => { stopped = true; video.cancelVideoFrameCallback(handle); };
  }
  const timer = setInterval(() => {
    if (!stopped && video.readyState >= HTMLMediaElement.HAVE_CURRENT_DATA) onFrame(performance.now());
  }, FALLBACK_POLL_MS);
  return () => { stopped = true; clearInterval(timer); };
}

/**
 * One copy of each camera frame, shared by the renderer (the live cube's source) and the poster
 * (head and light tracking): the video frame is converted (YUV → RGBA) once, by a GPU-side
 * drawImage into an (accelerated) canvas; the renderer's texImage2D of that canvas and the
 * poster's drawImage of it are then plain copies. Measured on SwiftShader (benchmarks/web_fps.py,
 * 1024×768): texImage2D of the <video> itself ~30 ms per camera frame; of this canvas ~0.5–5 ms.
 * (A willReadFrequently canvas, i.e. a CPU copy, was slower still: ~60 ms, it waits for the GPU.)
 */
export class FrameGrabber {
  constructor(video) {
    this.video = video;
    this.canvas = document.createElement('canvas');
    this.context = this.canvas.getContext('2d', { alpha: false, willReadFrequently: false });
    this.frames = 0;
  }

  /** Copy the video's current frame; returns false before the video has one. */
  grab() {
    const { videoWidth: w, videoHeight: h } = this.video;
    if (!(w > 0 && h > 0)) return false;
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    this.context.drawImage(this.video, 0, 0, w, h);
    this.frames += 1;
    return true;
  }
}

/**
 * Posts frames of `source` (a video, image or bitmap) to POST /api/frame, one at a time.
 *
 * post(source, captureTimeMs) draws the source to a width×height canvas, encodes a JPEG and
 * sends it with X-Frame-Time; it returns false (and counts a drop) when a frame is in flight.
 * onAnswer(answer, captureTimeMs) gets the server's JSON; onError(error) a failed post.
 */
export class FramePoster {
  constructor({ width, height, onAnswer, onError }) {
    this.canvas = document.createElement('canvas');
    this.canvas.width = width;
    this.canvas.height = height;
    this.context = this.canvas.getContext('2d', { alpha: false, willReadFrequently: false });
    this.onAnswer = onAnswer;
    this.onError = onError;
    this.inFlight = false;
    this.posted = 0;
    this.answered = 0;
    this.dropped = 0;
  }

  post(source, captureTimeMs) {
    if (this.inFlight) {
      this.dropped += 1;
      return false;
    }
    this.inFlight = true;
    this.context.drawImage(source, 0, 0, this.canvas.width, this.canvas.height);
    this.canvas.toBlob((blob) => this.#send(blob, captureTimeMs), 'image/jpeg', FRAME_JPEG_QUALITY);
    return true;
  }

  async #send(blob, captureTimeMs) {
    try {
      if (!blob) throw new Error('the browser could not encode the camera frame as JPEG');
      this.posted += 1;
      const response = await request('api/frame', {
        method: 'POST',
        headers: { 'Content-Type': 'image/jpeg', 'X-Frame-Time': captureTimeMs.toFixed(3) },
        body: blob,
      });
      const answer = await response.json();
      this.answered += 1;
      this.onAnswer(answer, captureTimeMs);
    } catch (error) {
      this.onError(error);
    } finally {
      this.inFlight = false;
    }
  }
}

/** `source` (video, image, bitmap) as a base64 JPEG (no data: prefix), at its own size. */
export function jpegBase64(source, quality = 0.92) {
  const width = source.videoWidth || source.naturalWidth || source.width;
  const height = source.videoHeight || source.naturalHeight || source.height;
  const canvas = document.createElement('canvas');
  canvas.width = width;
  canvas.height = height;
  canvas.getContext('2d').drawImage(source, 0, 0, width, height);
  return canvas.toDataURL('image/jpeg', quality).split(',', 2)[1];
}

/** The bracket's stops: the camera's own exposure, then 4 and 8 stops shorter (io/camera.py's). */
export const BRACKET_STOPS = [0, -4, -8];
/** Video frames let pass after each exposure change before one is kept (the sensor lags). */
export const BRACKET_SETTLE_FRAMES = 4;

/**
 * An exposure bracket through the Image Capture / MediaStream constraints (W3C mediacapture-image:
 * exposureMode "manual", exposureTime in 100 µs units): frames at the camera's exposure × 2^stop,
 * then back to exposureMode "continuous". Resolves to {frames: [base64 PNG], exposure_times:
 * [relative], reference} for POST /api/environment (web/layers.environment_from_bracket, merged by
 * OpenCV's Debevec merge), or null when the camera does not offer manual exposure time or ignores
 * it (the frames do not brighten with it): the page then keeps the single-frame light recovery.
 */
export async function captureBracket(track, grabber, video, stops = BRACKET_STOPS) {
  const caps = typeof track.getCapabilities === 'function' ? track.getCapabilities() : {};
  if (!(caps.exposureMode?.includes?.('manual') && caps.exposureTime)) return null;
  const base = track.getSettings().exposureTime;
  const { min, max } = caps.exposureTime;
  if (!(Number.isFinite(base) && base > 0)) return null;
  const frames = [];
  const times = [];
  const means = [];
  const settle = () => new Promise((resolve) => {
    let left = BRACKET_SETTLE_FRAMES;
    const stop = everyVideoFrame(video, () => {
      left -= 1;
      if (left <= 0) { stop(); resolve(); }
    });
  });
  try {
    for (const s of stops) {
      const t = Math.min(Math.max(base * 2 ** s, min), max);
      await track.applyConstraints({ advanced: [{ exposureMode: 'manual', exposureTime: t }] });
      await settle();
      if (!grabber.grab()) return null;
      const { width, height } = grabber.canvas;
      const pixels = grabber.context.getImageData(0, 0, width, height).data;
      let sum = 0;
      for (let i = 0; i < pixels.length; i += 4) sum += pixels[i] + pixels[i + 1] + pixels[i + 2];
      means.push(sum / pixels.length);
      frames.push(grabber.canvas.toDataURL('image/png').split(',', 2)[1]);
      times.push(t / base);
    }
  } finally {
    await track.applyConstraints({ advanced: [{ exposureMode: 'continuous' }] }).catch(() => {});
  }
  const order = times.map((t, k) => k).sort((a, b) => times[a] - times[b]);
  for (let k = 1; k < order.length; k++) {
    if (!(means[order[k]] > means[order[k - 1]])) return null;  // the camera ignored the setting
  }
  return { frames, exposure_times: times, reference: times.indexOf(Math.max(...times)) };
}
