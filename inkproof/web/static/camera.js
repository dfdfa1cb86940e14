// The webcam: open it, and post small frames of it to the server for head and light tracking.
//
// Frames never leave the machine: they go to the local server (127.0.0.1) only, which decodes
// them in memory. At most one frame is in flight: a frame that comes while the previous one is
// still being answered is dropped, never queued, so the eye is never older than one round trip.

import { request } from './api.js';

// The camera mode asked for: 640×480 is what nearly every webcam offers, and enough for the
// environment map (the renderer's cube faces are 16–512 texels).
export const CAMERA_CONSTRAINTS = { video: { width: 640, height: 480 }, audio: false };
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
export async function openCamera(video) {
  if (!navigator.mediaDevices?.getUserMedia) {
    throw { state: 'unavailable', reason: 'this browser has no camera access (getUserMedia) here' };
  }
  let stream;
  try {
    stream = await navigator.mediaDevices.getUserMedia(CAMERA_CONSTRAINTS);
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
      const response = await request('/api/frame', {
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
