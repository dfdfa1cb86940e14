"""The live viewer's page in a real browser: Debian's Chromium, headless, WebGL2 on SwiftShader.

Each test starts ``ViewServer`` in-process on the example card (CMYK + Gold) and opens the page in
Chromium (``tests/chromium.py``), with a synthetic face video as the webcam or with the camera
denied. The page posts what the test checks to the server (the test switches of docs/viewer.md,
"Page": ``report``, ``frames``, ``track``, ``eye``, ``scale``, ``pointer``); no DevTools protocol.

Chromium is required: without it these tests fail with a message saying how to install it.
"""

from __future__ import annotations

import math
from urllib.parse import urlencode

import numpy as np
import pytest

from chromium import launch
from inkproof import facevideo
from inkproof.facevideo import Keyframe
from inkproof.tracking import DEFAULT_EYE_MM

# How long a test waits for the page's report: Chromium's start (~1–2 s), the page's WebGL set-up
# on SwiftShader, and for the webcam test ~5 s of video; generous for a loaded 2-core machine.
REPORT_TIMEOUT_S = 60.0

# The fake webcam: the astronaut's face at the image's left (u = 0.30), 2 s still, moving to the
# image's right (u = 0.70) in 1 s, then still for 4 s. 15 fps at 320×240 (what the page posts).
# The plateaus are long so that the checks below hold whatever the video's start offset against
# the page's first frame (a few hundred ms: the camera opens before the page sees a frame).
FACE_SCRIPT = (
    Keyframe(0.0, 0.30, 0.42, 0.22),
    Keyframe(2.0, 0.30, 0.42, 0.22),
    Keyframe(3.0, 0.70, 0.42, 0.22),
    Keyframe(7.0, 0.70, 0.42, 0.22),
)
VIDEO_FPS = 15.0
VIDEO_SIZE = (320, 240)
# Windows of the page's track (ms since its first answered frame) that see each plateau, after
# the tracker's ease-in (0.4 s) and One Euro smoothing (~0.3 s), before the move / the loop.
# The first answered frame is up to ~0.3 s into the video. 15 answers a second when the machine is
# idle; loaded (SwiftShader sharing 2 cores with the tracker and other jobs) the page has been seen
# to stall for 1.2 s: a window may hold a single answer, and one converged answer on a still face
# is a measurement of the plateau (the filter holds a still face's eye within ~2 mm).
LEFT_WINDOW_MS = (450.0, 1700.0)
RIGHT_WINDOW_MS = (3700.0, 6000.0)
MIN_PLATEAU_SAMPLES = 1
# How long the page records its track (ms of capture time from its first answered frame): into the
# right plateau, a second before the video loops (Chromium plays the file in a loop).
TRACK_MS = 6000
# The eye's direction x / z agrees with the true face's to this: the Haar box is within ±10 % of
# the true box (facevideo), which moves x and z alike (x / z is the face's bearing from the camera
# and does not depend on the distance estimate), plus smoothing lag and JPEG noise.
BEARING_TOLERANCE = 0.04
# …and x itself within this fraction (the distance estimate follows the box width: ±10–15 %).
X_RELATIVE_TOLERANCE = 0.25

# Two fixed eyes for the gold/paper test: 250 mm left and right of centre, at the default distance.
EYE_LEFT = (-250.0, 0.0, 500.0)
EYE_RIGHT = (250.0, 0.0, 500.0)
# The gold must visibly move: the mean change over the metal (8-bit codes) is at least this …
GOLD_MEAN_CHANGE_CODES = 2.0
# … and at least this share of the metallic texels changes by more than one code.
GOLD_CHANGED_SHARE = 0.5


@pytest.fixture(scope="module")
def face_video_path(tmp_path_factory):
    """The fake webcam as .y4m (12 MB, made in ~1 s) and the true face boxes of its frames."""
    frames, truths = [], []
    for frame, truth in facevideo.face_video(FACE_SCRIPT, size=VIDEO_SIZE, fps=VIDEO_FPS):
        frames.append(frame)
        truths.append(truth)
    path = facevideo.write_video(tmp_path_factory.mktemp("video") / "face.y4m", frames, fps=VIDEO_FPS)
    return path, truths


@pytest.fixture(scope="module")
def card(examples_dir):
    return examples_dir / "card.tif"


def _server(card, out_dir, *, webcam):
    from inkproof.web.server import ViewServer

    return ViewServer.for_job(card, {}, webcam=webcam, out_dir=out_dir).start()


@pytest.fixture(scope="module")
def webcam_server(card, tmp_path_factory):
    server = _server(card, tmp_path_factory.mktemp("out-webcam"), webcam=True)
    yield server
    server.stop()


@pytest.fixture(scope="module")
def no_webcam_server(card, tmp_path_factory):
    server = _server(card, tmp_path_factory.mktemp("out-no-webcam"), webcam=False)
    yield server
    server.stop()


def page_url(server, **switches) -> str:
    return f"{server.url}&{urlencode(switches, safe=',;')}"


def run_page(server, name, *, video=None, deny_camera=False, extra_flags=(), pixels=False, **switches):
    """Open the page with the test switches, wait for its report ``name`` (and pixels)."""
    url = page_url(server, report=name, **switches)
    with launch(url, video=video, deny_camera=deny_camera, extra_flags=extra_flags) as browser:
        try:
            report = server.wait_report(name, REPORT_TIMEOUT_S)
            assert "error" not in report, f"the page failed: {report['error']}\n{browser.console()[-4000:]}"
            # the page posts its pixels before its report: they are there already
            image = server.wait_pixels(name, 5.0) if pixels else None
        except TimeoutError as error:
            raise AssertionError(f"{error}; page console:\n{browser.console()[-4000:]}") from None
    return report, image


# --- (a) the webcam: the eye follows the face ------------------------------------------------------


@pytest.fixture(scope="module")
def track_report(webcam_server, face_video_path):
    video, _ = face_video_path
    report, _ = run_page(webcam_server, "track", video=video, track=TRACK_MS)
    return report


def _plateau(track, window_ms):
    samples = [s for s in track if window_ms[0] <= s["t_ms"] <= window_ms[1]]
    assert len(samples) >= MIN_PLATEAU_SAMPLES, f"only {len(samples)} answered frames in {window_ms} ms: {track}"
    assert all(s["found"] for s in samples), f"face lost in {window_ms} ms: {samples}"
    return np.median(np.array([s["eye_mm"] for s in samples], np.float64), axis=0)


def test_camera_indicator_is_on_while_the_fake_webcam_runs(track_report):
    assert track_report["camera"] == "on"
    assert "Camera on" in track_report["indicator"]
    assert track_report["environment"] == "webcam"
    assert track_report["notice"] == ""
    assert track_report["frames_answered"] >= 6
    assert track_report["track"][-1]["t_ms"] >= TRACK_MS
    assert track_report["face_found"] is True


def test_reported_eye_moves_against_the_face_in_the_image(track_report, face_video_path):
    """Face at the image's left → viewer at +x; at its right → −x (the camera faces the viewer)."""
    _, truths = face_video_path
    left_truth, right_truth = truths[0].eye_mm(), truths[-1].eye_mm()
    assert left_truth[0] > 50 > -50 > right_truth[0]  # the script itself: well apart, either side
    left = _plateau(track_report["track"], LEFT_WINDOW_MS)
    right = _plateau(track_report["track"], RIGHT_WINDOW_MS)
    for seen, truth in ((left, left_truth), (right, right_truth)):
        assert math.copysign(1, seen[0]) == math.copysign(1, truth[0]), (seen, truth)
        assert abs(seen[0] / seen[2] - truth[0] / truth[2]) < BEARING_TOLERANCE, (seen, truth)
        assert abs(seen[0] - truth[0]) < X_RELATIVE_TOLERANCE * abs(truth[0]), (seen, truth)


def test_eye_age_is_the_time_since_its_camera_frame_was_captured(track_report):
    """The timing panel's frame-to-photon age: now − capture time, positive and below a second."""
    ages = [s["age_ms"] for s in track_report["track"]]
    assert all(a > 0 for a in ages)
    assert np.median(ages) < 1000.0
    assert 0 < track_report["eye_age_ms"] < 2000.0


# --- (b) the gold moves with the eye, the paper does not ------------------------------------------


@pytest.fixture(scope="module")
def two_eye_pixels(no_webcam_server):
    views = {}
    for name, eye in (("eye-left", EYE_LEFT), ("eye-right", EYE_RIGHT)):
        report, image = run_page(no_webcam_server, name, pixels=True, frames=3, scale=1,
                                 eye=",".join(f"{v:g}" for v in eye))
        views[name] = (report, image)
    return views


def test_gold_region_changes_between_two_eyes_and_paper_does_not(two_eye_pixels, no_webcam_server):
    static = no_webcam_server.static
    h, w = static.job.shape
    metal = np.zeros(h * w, bool)
    metal[static.gloss.index] = True
    metal = metal.reshape(h, w)
    # the texels next to metal too: a renderer filtering between texels may blend them
    near_metal = metal.copy()
    near_metal[1:] |= metal[:-1]
    near_metal[:-1] |= metal[1:]
    near_metal[:, 1:] |= near_metal[:, :-1].copy()
    near_metal[:, :-1] |= near_metal[:, 1:].copy()
    (left_report, left), (right_report, right) = two_eye_pixels["eye-left"], two_eye_pixels["eye-right"]
    assert left.shape == right.shape == (h, w, 4), "scale=1 is one canvas pixel per layer texel"
    assert left_report["eye_mm"] == list(EYE_LEFT) and right_report["eye_mm"] == list(EYE_RIGHT)
    diff = np.abs(left[..., :3].astype(np.int16) - right[..., :3].astype(np.int16)).max(axis=-1)
    assert np.all(diff[~near_metal] == 0), \
        f"{np.count_nonzero(diff[~near_metal])} paper/process pixels changed with the eye"
    strong_metal = np.zeros(h * w, bool)
    strong_metal[static.gloss.index[static.gloss.metallic > 0.5]] = True
    gold = diff[strong_metal.reshape(h, w)]
    assert gold.mean() >= GOLD_MEAN_CHANGE_CODES, gold.mean()
    assert np.mean(gold > 1) >= GOLD_CHANGED_SHARE, np.mean(gold > 1)


# --- (c) camera denied: pointer and preset, and the page says so ----------------------------------

POINTER_MOVES = ((0.75, 0.5), (0.25, 0.25), (0.5, 1.0))


@pytest.fixture(scope="module")
def denied_report(webcam_server):
    # a camera exists (the fake device) but permission is refused: NotAllowedError
    report, _ = run_page(webcam_server, "denied", deny_camera=True,
                         extra_flags=("--use-fake-device-for-media-stream",),
                         frames=3, pointer=";".join(f"{x:g},{y:g}" for x, y in POINTER_MOVES))
    return report


def test_denied_camera_falls_back_to_the_default_preset_with_a_notice(denied_report, webcam_server):
    preset = webcam_server.scene()["environment"]
    assert denied_report["camera"] == "denied"
    assert denied_report["indicator"] == ""
    assert denied_report["environment"] == f"preset:{preset}"
    assert denied_report["notice"].startswith("Camera unavailable (permission denied)")
    assert "move the mouse or drag to look" in denied_report["notice"]
    assert denied_report["notice"].endswith(f"environment: {preset}")
    assert denied_report["frames_posted"] == 0


def test_denied_camera_lets_the_pointer_steer_the_eye(denied_report):
    """±300 mm at the view area's edges (x right, y up), z at the default eye distance."""
    z = float(DEFAULT_EYE_MM[2])
    expected = [[(2 * fx - 1) * 300.0, (1 - 2 * fy) * 300.0, z] for fx, fy in POINTER_MOVES]
    assert denied_report["eye_source"] == "pointer"
    np.testing.assert_allclose(denied_report["pointer_eyes"], expected, atol=1.0)


# --- (d) --no-webcam: never asks for the camera ---------------------------------------------------


@pytest.fixture(scope="module")
def no_webcam_report(no_webcam_server, face_video_path):
    # a fake camera is there and would be granted without a prompt: the page must not open it
    video, _ = face_video_path
    report, _ = run_page(no_webcam_server, "no-webcam", video=video, frames=20)
    return report


def test_no_webcam_never_opens_the_camera(no_webcam_report, no_webcam_server):
    preset = no_webcam_server.scene()["environment"]
    assert no_webcam_report["camera"] == "off"
    assert no_webcam_report["indicator"] == ""
    assert no_webcam_report["frames_posted"] == 0
    assert no_webcam_report["environment"] == f"preset:{preset}"
    assert no_webcam_report["notice"].startswith("Webcam off (--no-webcam)")


def test_canvas_shows_the_page_at_its_physical_size(no_webcam_report, no_webcam_server):
    """No calibration in a fresh profile: CSS's 96 px per inch; the backing store in device pixels."""
    page_mm = no_webcam_server.scene()["page_mm"]
    css_px_per_mm = 96 / 25.4
    assert no_webcam_report["px_per_mm"] == pytest.approx(css_px_per_mm)
    np.testing.assert_allclose(no_webcam_report["css_px"], np.array(page_mm) * css_px_per_mm, rtol=1e-3)
    dpr = no_webcam_report["device_pixel_ratio"]
    np.testing.assert_allclose(no_webcam_report["canvas"], np.array(page_mm) * css_px_per_mm * dpr, atol=1.0)
    assert no_webcam_report["frames"] >= 20 and no_webcam_report["render_ms_p50"] >= 0


# --- exposure bracketing (issue #12): a camera without manual exposure keeps the live light -----


def test_bracket_switch_with_a_camera_without_manual_exposure_keeps_the_live_environment(
        webcam_server, face_video_path):
    """bracket=1 asks the camera for manual exposure (Image Capture constraints). Chromium's fake
    camera (a .y4m file) offers none, so the page must say so and stay on the live webcam
    environment, whose clipped lights the server recovers per frame (docs/model.md §6.5)."""
    video, _ = face_video_path
    report, _ = run_page(webcam_server, "bracket-fallback", video=video, bracket=1, frames=150)
    assert report["camera"] == "on" and report["environment"] == "webcam"
    assert report["notice"] == "This camera offers no manual exposure: the light is recovered from each frame"
