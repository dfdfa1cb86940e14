"""Scene-referred light (inkproof.gloss.light): the bracket merge, the single-frame estimator and
its failure cases, on frames of the virtual webcam (tests/virtual_webcam.py) whose truth is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

import virtual_webcam as vw
from inkproof.errors import InputError
from inkproof.gloss import light
from inkproof.gloss.environment import environment_from_frame, frame_to_rgb_linear

#: A radiance ramp from 2^-6 to 2^9 (15 stops) across 256 columns, the three channels apart.
RAMP_STOPS = (-6.0, 9.0)
#: The bracket for it: 10 and 5 stops down and the reference exposure (covers 2^9 unclipped).
RAMP_TIMES = (2.0 ** -10, 2.0 ** -5, 1.0)
#: Per column (noise averages out along one) the median of merged / true radiance, wherever the
#: truth lies in [0.02, 200]: its error's median and maximum over the columns. Known response
#: (sRGB, what the virtual webcam encodes with): measured 2.1 % median, 7.4 % at worst. Response
#: calibrated from the 3 frames themselves (cv2.createCalibrateDebevec): measured 5.9 % median,
#: 64 % at worst (the calibration sees few samples in each tone) — why the known one is default.
MERGE_KNOWN_RTOL = (0.03, 0.09)
MERGE_CALIBRATED_RTOL = (0.10, 0.80)


def _ramp() -> np.ndarray:
    w, h = 256, 48
    ramp = np.exp2(np.linspace(*RAMP_STOPS, w))[None, :, None] * np.array([1.0, 0.9, 0.8])
    return np.broadcast_to(ramp, (h, w, 3)).astype(np.float32).copy()


def _bracket(radiance):
    times = np.array(RAMP_TIMES, np.float32)
    frames = [vw.capture(radiance, t, seed=i, jpeg_quality=None) for i, t in enumerate(times)]
    return frames, times


def _blob(sigma_px: float, peak: float, *, floor: float = 0.1, size=(160, 120)) -> np.ndarray:
    """Radiance of a round lamp: a Gaussian of ``peak`` over a ``floor`` room, RGB."""
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = (xx - w / 2) ** 2 + (yy - h / 2) ** 2
    lum = floor + peak * np.exp(-r2 / (2 * sigma_px ** 2))
    return np.repeat(lum[..., None], 3, axis=2).astype(np.float32)


class TestMergeBracket:
    @pytest.mark.parametrize("calibrate, rtol", [(False, MERGE_KNOWN_RTOL),
                                                 (True, MERGE_CALIBRATED_RTOL)])
    def test_merge_recovers_the_radiance_of_synthetic_exposures(self, calibrate, rtol):
        radiance = _ramp()
        frames, times = _bracket(radiance)
        merged = light.merge_bracket(frames, times, reference=2, calibrate=calibrate)[..., ::-1]
        assert merged.dtype == np.float32 and np.isfinite(merged).all() and merged.min() >= 0
        ratio = np.median(merged / radiance, axis=0)  # per column and channel
        inside = (radiance[0] > 0.02) & (radiance[0] < 200)
        assert inside[:, 0].sum() > 150  # most of the ramp is tested, over 13 stops
        error = np.abs(ratio[inside] - 1)
        assert np.median(error) <= rtol[0] and error.max() <= rtol[1]

    def test_merge_goes_on_above_the_reference_frames_clip(self):
        radiance = _ramp()
        frames, times = _bracket(radiance)
        merged = light.merge_bracket(frames, times, reference=2)
        assert merged.max() > 100  # the 8-bit reference stops at 1; 2^9 is recorded
        single = frame_to_rgb_linear(frames[2])
        assert single.max() <= 1.0

    def test_merge_keeps_the_reference_frame_where_it_is_well_exposed(self):
        radiance = _ramp()
        frames, times = _bracket(radiance)
        merged = light.merge_bracket(frames, times, reference=2)
        ref_codes = frames[2].max(axis=2)
        keep = ref_codes < light.SHOULDER_CODES[0]
        np.testing.assert_array_equal(merged[keep], frame_to_rgb_linear(frames[2])[..., ::-1][keep])

    @pytest.mark.parametrize("frames, times", [
        ([np.zeros((4, 4, 3), np.uint8)], [1.0]),
        ([np.zeros((4, 4, 3), np.uint8)] * 2, [1.0]),
        ([np.zeros((4, 4, 3), np.uint8)] * 2, [1.0, 0.0]),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)], [1.0, 2.0]),
        ([np.zeros((4, 4, 3), np.float32)] * 2, [1.0, 2.0]),
    ])
    def test_bad_bracket_raises_input_error(self, frames, times):
        with pytest.raises(InputError):
            light.merge_bracket(frames, times)


class TestEstimator:
    @pytest.mark.parametrize("sigma_px, peak", [(5.0, 200.0), (10.0, 50.0), (20.0, 20.0)])
    def test_a_round_lamp_is_recovered_within_a_factor_of_three(self, sigma_px, peak):
        """A Gaussian lamp: the recovered gain lies between the clip (gain 1) and 3× the true mean
        radiance over its clipped pixels (a Gaussian's log falls faster outside than inside, so
        the falloff continued inwards over-estimates: measured 1.4–2.9×)."""
        radiance = _blob(sigma_px, peak, size=(640, 480))
        frame = vw.capture(radiance, 1.0)
        (estimate,) = light.estimate_clipped_lights(frame)
        clipped = light.clipped_weight(frame_to_rgb_linear(frame).min(axis=2)) > 0.5
        true_mean = float(radiance[..., 0][clipped].mean())
        assert true_mean > 5  # the lamp really is far over the clip
        assert true_mean / 1.5 < estimate.gain < 3 * true_mean

    def test_recovered_frame_is_the_decode_outside_the_lights_box_and_brighter_inside(self):
        frame = vw.capture(_blob(8.0, 80.0), 1.0)
        (estimate,) = light.estimate_clipped_lights(frame)
        recovered = light.recover_frame(frame, [estimate])
        decoded = frame_to_rgb_linear(frame)[..., ::-1]
        x0, y0, x1, y1 = estimate.box_px
        outside = np.ones(frame.shape[:2], bool)
        outside[y0:y1, x0:x1] = False
        np.testing.assert_array_equal(recovered[outside], decoded[outside])
        assert recovered.max() == pytest.approx(decoded.max() * estimate.gain, rel=1e-5)

    def test_environment_from_the_recovered_frame_has_its_light_at_the_lamp(self):
        frame = vw.capture(_blob(8.0, 80.0), 1.0)
        env = environment_from_frame(light.recover_frame(frame), face_size=32)
        plain = environment_from_frame(frame, face_size=32)
        assert env.light.rgb_linear.max() > 3 * plain.light.rgb_linear.max()
        np.testing.assert_allclose(env.light.direction, plain.light.direction, atol=1e-6)


class TestEstimatorFailureCases:
    """docs/model.md, "Light model": what the estimator does where it has nothing to go on."""

    def test_no_light_in_view_gains_nothing(self):
        frame = vw.capture(_blob(10.0, 0.5, floor=0.2), 1.0)  # a bright patch, far below the clip
        assert light.estimate_clipped_lights(frame) == ()
        np.testing.assert_array_equal(light.recover_frame(frame), frame_to_rgb_linear(frame)[..., ::-1])

    @pytest.mark.parametrize("code", [0, 255])
    def test_black_and_blown_out_frames_gain_nothing_and_stay_finite(self, code):
        frame = np.full((120, 160, 3), code, np.uint8)
        lights = light.estimate_clipped_lights(frame)
        assert all(x.gain == 1.0 for x in lights)  # blown out: one region, no ring around it
        recovered = light.recover_frame(frame, lights)
        assert np.isfinite(recovered).all()
        np.testing.assert_array_equal(recovered, frame_to_rgb_linear(frame)[..., ::-1])

    def test_white_wall_gains_far_less_than_a_lamp_of_its_size(self):
        """A wall in full light, clipped over a third of the frame, with a surround that falls
        off slowly (a broad gradient), against a lamp of the same clipped area and a dark room."""
        w, h = 160, 120
        xx = np.arange(w)[None, :] * np.ones((h, 1))
        wall = np.clip(1.3 - np.abs(xx - 40) / 90, 0.05, None)  # clipped within ~27 px of x = 40
        wall_frame = vw.capture(np.repeat(wall[..., None], 3, 2).astype(np.float32), 1.0)
        (wall,) = light.estimate_clipped_lights(wall_frame)
        # a Gaussian of peak 40 is clipped out to r = σ √(2 ln(40 / 0.95)) = 2.74 σ
        lamp_frame = vw.capture(_blob(math.sqrt(wall.area_px / math.pi) / 2.74, 40.0), 1.0)
        (lamp,) = light.estimate_clipped_lights(lamp_frame)
        assert lamp.area_px == pytest.approx(wall.area_px, rel=0.5)
        assert 1.0 <= wall.gain < 1.6 and lamp.gain > 5 * wall.gain

    def test_nearby_frames_give_nearby_gains(self):
        """No jump: the same lamp with fresh noise, and exposed 1/8 stop apart, moves the gain by
        a little (the weights are soft, the falloff a fit over rings)."""
        radiance = _blob(8.0, 60.0)
        gains = [light.estimate_clipped_lights(vw.capture(radiance, 2 ** (k / 8), seed=k))[0].gain
                 for k in range(4)]
        steps = np.abs(np.diff(np.log2(gains)))
        assert np.isfinite(gains).all() and steps.max() < 0.5  # < half a stop per 1/8-stop step

    def test_a_lamp_appearing_gradually_raises_the_gain_without_a_jump(self):
        gains = []
        for peak in np.linspace(0.5, 3.0, 11):  # from below the clip to 3× over it
            lights = light.estimate_clipped_lights(vw.capture(_blob(8.0, peak), 1.0))
            gains.append(lights[0].gain if lights else 1.0)
        assert gains[0] == 1.0 and all(math.isfinite(g) and g >= 1 for g in gains)
        assert np.abs(np.diff(np.log2(gains))).max() < 1.0


class TestClippedLightTracker:
    def test_gain_eases_towards_a_new_lamp_instead_of_jumping(self):
        tracker = light.ClippedLightTracker()
        dim, bright = vw.capture(_blob(8.0, 0.5), 1.0), vw.capture(_blob(8.0, 80.0), 1.0)
        assert tracker.update(dim, 0.0) == ()
        target = light.estimate_clipped_lights(bright)[0].stops
        (first,) = tracker.update(bright, 1 / 30)
        assert 0 < first.stops < 0.5 * target  # comes on gradually
        for k in range(2, 60):
            (last,) = tracker.update(bright, k / 30)
        assert last.stops == pytest.approx(target, rel=0.01)


class TestSceneReferredFrame:
    def test_float_frames_pass_and_8bit_frames_are_recovered_unless_asked_not_to(self):
        frame = vw.capture(_blob(8.0, 80.0), 1.0)
        linear = np.ones((4, 4, 3), np.float32) * 7
        assert light.scene_referred_frame(linear) is linear
        assert light.scene_referred_frame(frame, recover=False) is frame
        assert light.scene_referred_frame(frame).max() > 1


class TestViewerUploads:
    """The viewer's environment uploads (web/layers.environment_from_bytes): an exposure bracket the
    page captured, and an HDR webcam frame, both scene-referred."""

    def test_bracket_posted_as_json_is_merged_into_a_scene_referred_environment(self):
        import base64
        import json

        import cv2

        from inkproof.web.layers import environment_from_bytes

        radiance = _blob(8.0, 80.0)
        times = [2.0 ** -8, 2.0 ** -4, 1.0]
        frames = [vw.capture(radiance, t, seed=k, jpeg_quality=None) for k, t in enumerate(times)]
        b64 = [base64.b64encode(cv2.imencode(".png", f)[1].tobytes()).decode() for f in frames]
        body = json.dumps({"frames": b64, "exposure_times": times, "reference": 2}).encode()
        env = environment_from_bytes(body, face_size=32, name="bracket.json")
        single = environment_from_frame(frames[2], face_size=32)
        assert "exposure bracket of 3 frames" in env.source
        assert env.light.rgb_linear.max() > 5 * single.light.rgb_linear.max()

    @pytest.mark.parametrize("body", [b"{", b'{"frames": [], "exposure_times": []}',
                                      b'{"frames": ["@@", "@@"], "exposure_times": [1, 2]}'])
    def test_bad_bracket_upload_is_an_input_error(self, body):
        from inkproof.web.layers import environment_from_bytes

        with pytest.raises(InputError):
            environment_from_bytes(body, face_size=32, name="bracket.json")

    def test_hdr_upload_that_is_not_two_to_one_is_a_scene_referred_frame(self, tmp_path):
        import cv2

        from inkproof.web.layers import environment_from_bytes

        linear_bgr = _blob(8.0, 80.0)  # 160 × 120, 4:3, radiance up to 80
        path = tmp_path / "frame.hdr"
        assert cv2.imwrite(str(path), linear_bgr)
        env = environment_from_bytes(path.read_bytes(), face_size=32, name="frame.hdr")
        assert "webcam frame 160x120" in env.source and env.levels[0].max() > 10


def test_viewer_refuses_a_linear_still_frame_with_one_line_naming_it(tmp_path, examples_dir):
    import cv2

    from inkproof.web.server import ViewServer

    path = tmp_path / "frame.hdr"
    assert cv2.imwrite(str(path), _blob(8.0, 80.0))
    with pytest.raises(InputError, match="8-bit image") as info:
        ViewServer.for_job(examples_dir / "card.tif", {}, frame_path=path, webcam=False)
    assert "frame.hdr" in str(info.value) and "\n" not in str(info.value)


def test_a_coloured_lamp_is_reinstated_in_the_colour_of_its_unclipped_surround():
    """A fully clipped pixel is white whatever the lamp's colour; the reinstated light takes the
    colour of the ring around it that clipped in no channel (a bluish lamp stays bluish)."""
    rgb = np.array([0.80, 0.90, 1.00], np.float32)
    frame = vw.capture((_blob(8.0, 80.0) * rgb).astype(np.float32), 1.0)  # RGB radiance in
    (lamp,) = light.estimate_clipped_lights(frame)
    np.testing.assert_allclose(lamp.rgb, rgb, atol=0.05)
    recovered = light.recover_frame(frame, [lamp])  # BGR
    peak = recovered[np.unravel_index(np.argmax(recovered[..., 0]), recovered.shape[:2])][::-1]
    np.testing.assert_allclose(peak / peak.max(), rgb, atol=0.05)
