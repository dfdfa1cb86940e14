"""The live viewer's server (inkproof.web.server, docs/viewer.md): what it refuses, what it sends,
what the posted camera frames do, and the ``inkproof view`` command around it.

Real parts throughout: a real server on 127.0.0.1, the example card, the example webcam frames,
real HTTP over a socket (http.client, so request lines go out byte for byte as written here)."""

from __future__ import annotations

import http.client
import io
import json
import re
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from inkproof import cli, render
from inkproof.gloss import dfg, environment as envmod
from inkproof.web.server import (CSP, MAX_BODY_BYTES, MAX_FRAME_BYTES, TOKEN_COOKIE, ViewServer, is_loopback,
                                 whitelist)

ROOT = Path(__file__).resolve().parent.parent
CARD = ROOT / "examples" / "card.tif"
FRAMES = ROOT / "examples" / "frames"
#: float16 keeps 11 significant bits: a value read back from a layer is within half an ulp of the
#: float32 it came from (relative 2⁻¹¹), plus float16's subnormal step near 0.
F16_RTOL = 2.0 ** -11
F16_ATOL = 2.0 ** -24
#: The head trackers' tests (tests/test_tracking.py) find the example heads at x = −149 / +152 mm;
#: after the tracker has eased in (REACQUIRE_S = 0.4 s) the eye must be well to that side.
SIDE_MM = 100.0


# ----------------------------------------------------------------------------------------------
# fixtures and helpers
# ----------------------------------------------------------------------------------------------


def _static_dir(folder: Path) -> Path:
    """A page folder of our own (the real one belongs to the page's helper and may change)."""
    (folder / "gl").mkdir(parents=True)
    (folder / "index.html").write_text("<!doctype html><title>inkproof view test page</title>\n")
    (folder / "app.js").write_text("export const app = 1;\n")
    (folder / "gl" / "render.js").write_text("export const gl = 2;\n")
    (folder / "style.css").write_text("body { margin: 0 }\n")
    (folder / ".hidden.js").write_text("secret\n")
    (folder / "notes.py").write_text("print('not a page file')\n")
    (folder / "passwd.js").symlink_to("/etc/passwd")
    return folder


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("view-out")


@pytest.fixture(scope="module")
def srv(tmp_path_factory, out_dir):
    """The example card served read-only (tests here do not change its inks)."""
    static = _static_dir(tmp_path_factory.mktemp("static"))
    server = ViewServer.for_job(CARD, {}, out_dir=out_dir, static_dir=static).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A second server for the tests that change inks and save files (its own out dir)."""
    out = tmp_path_factory.mktemp("view-work")
    server = ViewServer.for_job(CARD, {}, out_dir=out, static_dir=tmp_path_factory.mktemp("empty")).start()
    yield server
    server.stop()


def request(server, method: str, path: str, *, body: bytes | None = None, headers: dict | None = None,
            token: bool = True, host: str | None = None, length: int | None = None):
    """One raw HTTP request: (status, headers, body). ``host=""`` sends no Host header."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        if host != "":
            conn.putheader("Host", host if host is not None else f"127.0.0.1:{server.port}")
        if token:
            conn.putheader("X-Inkproof-Token", server.token)
        for k, v in (headers or {}).items():
            conn.putheader(k, v)
        if body is not None or length is not None or method == "POST":
            conn.putheader("Content-Length", str(length if length is not None else len(body or b"")))
        conn.endheaders()
        if body:
            conn.send(body)
        r = conn.getresponse()
        return r.status, r.headers, r.read()
    finally:
        conn.close()


def post_json(server, path: str, obj) -> tuple[int, object]:
    status, _, data = request(server, "POST", path, body=json.dumps(obj).encode(),
                              headers={"Content-Type": "application/json"})
    return status, (json.loads(data) if status == 200 else data.decode())


def f16(data: bytes, shape) -> np.ndarray:
    return np.frombuffer(data, "<f2").reshape(shape).astype(np.float32)


def one_line(data: bytes) -> str:
    text = data.decode("utf-8")
    assert text.endswith("\n") and "\n" not in text[:-1], text
    return text.strip()


# ----------------------------------------------------------------------------------------------
# refusals
# ----------------------------------------------------------------------------------------------


def test_requests_without_the_token_are_refused(srv):
    for path in ("/", "/api/scene", "/api/layer/diffuse", "/static/app.js", "/nothing-here"):
        status, headers, body = request(srv, "GET", path, token=False)
        assert status == 403, path
        assert one_line(body) == "missing or wrong token"
        assert headers["Set-Cookie"] is None
    status, _, _ = request(srv, "POST", "/api/frame", body=b"x" * 100, token=False)
    assert status == 403


def test_a_wrong_token_or_the_token_in_another_case_is_refused(srv):
    wrong = [srv.token[:-1], srv.token + "x", srv.token.swapcase(), "", "Bearer-" + srv.token]
    for bad in wrong:
        assert request(srv, "GET", "/api/scene", token=False, headers={"X-Inkproof-Token": bad})[0] == 403
        assert request(srv, "GET", f"/api/scene?token={bad}", token=False)[0] == 403
        assert request(srv, "GET", "/api/scene", token=False, headers={"Cookie": f"{TOKEN_COOKIE}={bad}"})[0] == 403
    # the right token in each of the three places is accepted
    assert request(srv, "GET", f"/api/scene?token={srv.token}", token=False)[0] == 200
    assert request(srv, "GET", "/api/scene", token=False, headers={"X-Inkproof-Token": srv.token})[0] == 200
    assert request(srv, "GET", "/api/scene", token=False,
                   headers={"Cookie": f"other=1; {TOKEN_COOKIE}={srv.token}"})[0] == 200


def test_paths_outside_the_whitelist_are_not_found(srv):
    server_py = (ROOT / "inkproof" / "web" / "server.py").read_bytes()
    paths = ["/static/../server.py", "/static/../../web/server.py", "/%2e%2e/inkproof/web/server.py",
             "/static/%2e%2e/server.py", "/static/..%2fserver.py", "/etc/passwd", "//etc/passwd",
             "/static/", "/static", "/static/.hidden.js", "/static/notes.py", "/static/passwd.js",
             "/shaders/../pyproject.toml", "/static/app.js/", "/STATIC/app.js", "/api/unknown",
             "/api/layer/../../etc/passwd", "/api/environment/../../etc/passwd", "/api/layer/nope",
             "/api/environment/nowhere", "/index.html"]
    for path in paths:
        status, headers, body = request(srv, "GET", path)
        assert status == 404, path
        assert b"root:" not in body and body != server_py
        assert len(body.splitlines()) == 1, path
    assert request(srv, "POST", "/api/unknown", body=b"{}")[0] == 404


def test_a_wrong_host_header_is_refused(srv):
    port = srv.port
    for host in ("evil.example", f"evil.example:{port}", f"127.0.0.1:{port + 1}", "127.0.0.1",
                 f"0.0.0.0:{port}", f"192.0.2.2:{port}", f"localhost.evil.example:{port}", ""):
        status, _, body = request(srv, "GET", "/api/scene", host=host)
        assert status == 403, host
        assert one_line(body) == "wrong Host header"
    assert request(srv, "GET", "/api/scene", host=f"localhost:{port}")[0] == 200
    assert request(srv, "GET", "/api/scene", host=f"LocalHost:{port}")[0] == 200


def _other_local_addresses() -> list[str]:
    """IPv4 addresses of this machine's interfaces other than 127.0.0.1."""
    found = set()
    try:
        found.update(a for a in socket.gethostbyname_ex(socket.gethostname())[2])
    except OSError:
        pass
    try:
        out = subprocess.run(["ip", "-o", "-4", "addr"], capture_output=True, text=True, timeout=10).stdout
        found.update(re.findall(r"inet (\d+\.\d+\.\d+\.\d+)/", out))
    except (OSError, subprocess.TimeoutExpired):
        pass
    return sorted(found - {"127.0.0.1"})


def test_the_socket_listens_on_127_0_0_1_only(srv):
    assert srv._httpd.socket.getsockname()[0] == "127.0.0.1"
    others = _other_local_addresses()
    if not others:
        pytest.skip("this machine has no local address besides 127.0.0.1")
    for address in others:
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection((address, srv.port), timeout=5).close()


def test_only_loopback_peers_count_as_local():
    for address in ("127.0.0.1", "127.0.0.2", "::1", "::ffff:127.0.0.1"):
        assert is_loopback(address), address
    for address in ("192.0.2.2", "0.0.0.0", "10.0.0.1", "::", "fd00::2", "::ffff:192.0.2.2", "localhost", ""):
        assert not is_loopback(address), address


def test_other_methods_are_not_allowed(srv):
    for method in ("PUT", "DELETE", "PATCH", "OPTIONS"):
        assert request(srv, method, "/api/scene", body=b"")[0] == 405
        assert request(srv, method, "/api/scene", body=b"", token=False)[0] == 403
    assert request(srv, "POST", "/api/scene", body=b"{}")[0] == 405
    assert request(srv, "GET", "/api/frame")[0] == 405


def test_a_body_over_the_limit_is_refused_unread(srv):
    status, headers, body = request(srv, "POST", "/api/frame", length=MAX_FRAME_BYTES + 1)
    assert status == 413 and headers["Connection"] == "close"
    assert request(srv, "POST", "/api/report-pixels?name=x&width=1&height=1", length=MAX_BODY_BYTES + 1)[0] == 413


# ----------------------------------------------------------------------------------------------
# what is served
# ----------------------------------------------------------------------------------------------


def test_the_whitelist_holds_the_page_files_and_shaders_present_at_start(srv, tmp_path):
    files = srv.files
    page = {p for p in files if p.startswith("/static/")}
    assert page == {"/static/index.html", "/static/app.js", "/static/gl/render.js", "/static/style.css"}
    assert files["/"] == files["/static/index.html"]
    shaders = {p for p in files if p.startswith("/shaders/")}
    from inkproof.resources import shaders_dir
    on_disk = {f"/shaders/{p.relative_to(shaders_dir()).as_posix()}" for p in shaders_dir().rglob("*")
               if p.suffix in (".glsl", ".vert", ".frag")}
    assert shaders == on_disk
    # a file that appears later is not served
    late = Path(files["/static/app.js"]).parent / "late.js"
    late.write_text("export const late = 1;\n")
    try:
        assert request(srv, "GET", "/static/late.js")[0] == 404
    finally:
        late.unlink()
    assert whitelist(tmp_path / "missing", None) == {}


def test_the_cookie_is_set_by_the_page_and_then_authorises(srv):
    status, headers, body = request(srv, "GET", f"/?token={srv.token}", token=False)
    assert status == 200 and b"inkproof view test page" in body
    cookie = headers["Set-Cookie"]
    assert cookie.startswith(f"{TOKEN_COOKIE}={srv.token};")
    assert {"HttpOnly", "SameSite=Strict", "Path=/"} <= {p.strip() for p in cookie.split(";")}
    jar = {"Cookie": cookie.split(";")[0]}
    status, headers, body = request(srv, "GET", "/static/gl/render.js", token=False, headers=jar)
    assert status == 200 and body == b"export const gl = 2;\n"
    assert request(srv, "GET", "/api/scene", token=False, headers={"Cookie": f"{TOKEN_COOKIE}=x"})[0] == 403


def test_every_response_has_its_content_type_no_store_and_the_csp(srv):
    cases = {"/": "text/html", "/static/app.js": "text/javascript", "/static/style.css": "text/css",
             "/api/scene": "application/json", "/api/layer/diffuse": "application/octet-stream",
             "/api/dfg": "application/octet-stream", "/api/environment/studio": "application/octet-stream"}
    shader = next((p for p in srv.files if p.startswith("/shaders/")), None)
    if shader is not None:
        cases[shader] = "text/plain"
    for path, ctype in cases.items():
        status, headers, _ = request(srv, "GET", path)
        assert status == 200, path
        assert headers["Content-Type"].split(";")[0] == ctype, path
    for path, token in (("/api/scene", True), ("/api/scene", False), ("/nope", True)):
        status, headers, _ = request(srv, "GET", path, token=token)
        assert headers["Cache-Control"] == "no-store"
        assert headers["Content-Security-Policy"] == CSP
        assert headers["X-Content-Type-Options"] == "nosniff"


def test_layers_decode_to_the_static_layers_within_float16_precision(srv):
    static = srv.static
    h, w = static.job.shape
    n = h * w
    g = static.gloss
    got = {}
    for name, channels in (("diffuse", 4), ("f0_metallic", 4), ("roughness", 1)):
        status, headers, body = request(srv, "GET", f"/api/layer/{name}")
        assert status == 200 and headers["X-Inkproof-Shape"] == f"{h},{w},{channels}"
        got[name] = f16(body, (h, w, channels)).reshape(n, channels)
    np.testing.assert_allclose(got["diffuse"][:, :3], static.rgb_diffuse.reshape(n, 3), rtol=F16_RTOL, atol=F16_ATOL)
    assert np.all(got["diffuse"][:, 3] == 1)
    np.testing.assert_allclose(got["f0_metallic"][g.index, :3], g.f0, rtol=F16_RTOL, atol=F16_ATOL)
    np.testing.assert_allclose(got["f0_metallic"][g.index, 3], g.metallic, rtol=F16_RTOL, atol=F16_ATOL)
    np.testing.assert_allclose(got["roughness"][g.index, 0], g.roughness, rtol=F16_RTOL, atol=F16_ATOL)
    bare = np.ones(n, bool)
    bare[g.index] = False
    assert bare.any() and np.all(got["f0_metallic"][bare] == 0) and np.all(got["roughness"][bare] == 1)
    assert request(srv, "GET", "/api/layer/normals")[0] == 404  # flat paper: no normal layer
    status, _, body = request(srv, "GET", "/api/dfg")
    np.testing.assert_allclose(f16(body, (dfg.DFG_SIZE, dfg.DFG_SIZE, 2)), dfg.dfg_table(), rtol=F16_RTOL,
                               atol=F16_ATOL)


def _para_encode(x: np.ndarray, fn: dict) -> np.ndarray:
    """Inverse of an ICC parametric type-3 curve Y = (aX + b)^g (X ≥ d), cX (X < d): what the shader does."""
    assert fn["kind"] == "para" and fn["function_type"] == 3
    g, a, b, c, d, _, _ = fn["params"]
    knee = (a * d + b) ** g
    return np.where(x >= knee, (x ** (1 / g) - b) / a, x / c)


def test_the_scene_describes_the_job_at_view_resolution(srv):
    status, _, body = request(srv, "GET", "/api/scene")
    scene = json.loads(body)
    static = srv.static
    assert (scene["width"], scene["height"]) == (502, 325)  # 1004 × 650 px at 300 dpi → 150 dpi
    assert scene["dpi"] == pytest.approx([150.0, 150.0], rel=2e-3)
    assert scene["page_mm"] == pytest.approx([85.0, 55.0], abs=0.1)  # the card keeps its size in mm
    face = render.face_size_for(static.gloss)
    assert scene["face_size"] == face == 32  # Gold r = 0.2 needs 32 texels
    plan = dfg.plan_up_to(face, float(static.gloss.roughness.max()))
    assert [p["alpha"] for p in scene["prefilter_plan"]] == [lv.alpha for lv in plan]
    assert scene["dfg"]["size"] == dfg.DFG_SIZE
    assert scene["separations"] == ["Cyan", "Magenta", "Yellow", "Black", "Gold"]
    assert scene["inks"]["Gold"]["metallic"] and scene["inks"]["Gold"]["roughness"] == pytest.approx(0.2)
    assert not scene["inks"]["Black"]["metallic"]
    assert scene["environments"] == list(envmod.preset_names())
    assert scene["default_eye_mm"] == [0.0, 0.0, 500.0]
    assert scene["metal_fraction_of_page"] == pytest.approx(static.gloss.coverage_fraction())
    # the display's transfer curve, as the shader evaluates it, is inkproof's encode
    x = np.linspace(0, 1, 4097, dtype=np.float32)
    from inkproof.color.icc import transfer_encode
    encoded = transfer_encode(np.repeat(x[:, None], 3, 1), "sRGB")[:, 0]
    assert np.abs(_para_encode(x.astype(np.float64), scene["display_encode"]) - encoded).max() < 1e-5
    from inkproof.color.icc import display_from_xyz_d50
    np.testing.assert_array_equal(np.array(scene["display_encode"]["display_from_xyz_d50"], np.float32),
                                  display_from_xyz_d50("sRGB"))


def test_a_preset_environment_is_its_level_0_cube_with_the_light(srv):
    face = srv.scene()["face_size"]
    status, headers, body = request(srv, "GET", "/api/environment/office")
    env = envmod.load_environment("office", face_size=face)
    cube = f16(body, (6, face, face, 4))
    np.testing.assert_allclose(cube[..., :3], env.levels[0], rtol=F16_RTOL, atol=F16_ATOL)
    assert np.all(cube[..., 3] == 1)
    light = json.loads(headers["X-Inkproof-Light"])
    assert light["direction"] == pytest.approx(env.light.direction.tolist())
    assert light["rgb_linear"] == pytest.approx(env.light.rgb_linear.tolist())


def test_an_uploaded_hdr_decodes_in_memory_to_the_preset_it_came_from(srv):
    face = srv.scene()["face_size"]
    path = ROOT / "profiles" / "environments" / "studio_small_03_1k.hdr"
    status, headers, body = request(srv, "POST", "/api/environment", body=path.read_bytes(), headers={"X-Filename": "my.hdr"})
    assert status == 200
    preset = envmod.load_environment(str(path), face_size=face)  # the file as read from disk (the preset turns it)
    np.testing.assert_allclose(f16(body, (6, face, face, 4))[..., :3], preset.levels[0], rtol=F16_RTOL, atol=F16_ATOL)
    assert json.loads(headers["X-Inkproof-Light"])["direction"] == pytest.approx(preset.light.direction.tolist())
    status, _, body = request(srv, "POST", "/api/environment", body=b"#?RADIANCE\nnot really\n")
    assert status == 400 and "resolution line" in one_line(body)
    assert request(srv, "POST", "/api/environment", body=b"GIF89a...")[0] == 400


# ----------------------------------------------------------------------------------------------
# camera frames
# ----------------------------------------------------------------------------------------------


def _post_frames(server, path: Path, t0_ms: float, count: int, step_ms: float = 100.0) -> dict:
    data = path.read_bytes()
    answer = None
    for i in range(count):
        status, _, body = request(server, "POST", "/api/frame", body=data,
                                  headers={"Content-Type": "image/jpeg", "X-Frame-Time": f"{t0_ms + i * step_ms}"})
        assert status == 200, body
        answer = json.loads(body)
    return answer


def test_head_left_and_right_frames_move_the_eye_to_their_side_and_are_never_written(
        srv, out_dir, tmp_path, monkeypatch):
    private_tmp = tmp_path / "tmp"
    private_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private_tmp))  # where any tempfile would go
    left = _post_frames(srv, FRAMES / "webcam-head-left.jpg", 0.0, 8)  # 0.7 s: eased in (0.4 s)
    assert left["found"] and left["eye_mm"][0] < -SIDE_MM
    assert left["frame_time"] == 700.0 and left["server_ms"] > 0
    right = _post_frames(srv, FRAMES / "webcam-head-right.jpg", 800.0, 9)  # a jump: confirmed, eased in
    assert right["found"] and right["eye_mm"][0] > SIDE_MM
    for answer in (left, right):
        light = answer["light"]
        assert np.linalg.norm(light["direction"]) == pytest.approx(1.0, abs=1e-5)
        assert np.all(np.isfinite(light["rgb_linear"])) and light["solid_angle_sr"] > 0
    assert list(out_dir.iterdir()) == [] and list(private_tmp.iterdir()) == []


def test_a_still_frame_places_the_eye_at_once_without_the_trackers(srv):
    from inkproof.tracking import locate_head

    frames_before = srv._head.frames
    status, _, body = request(srv, "POST", "/api/frame?still=1", body=(FRAMES / "webcam-head-left.jpg").read_bytes())
    answer = json.loads(body)
    expected = locate_head(cv2.imread(str(FRAMES / "webcam-head-left.jpg")))
    assert status == 200 and answer["found"] and answer["eye_mm"] == pytest.approx(expected.eye_mm.tolist())
    assert answer["eye_mm"][0] < -SIDE_MM and srv._head.frames == frames_before


def test_a_black_frame_finds_no_face_and_gives_a_finite_light(srv):
    ok, jpeg = cv2.imencode(".jpg", np.zeros((240, 320, 3), np.uint8))
    status, _, body = request(srv, "POST", "/api/frame", body=jpeg.tobytes())  # no X-Frame-Time: own clock
    assert status == 200
    answer = json.loads(body)
    assert answer["found"] is False and answer["frame_time"] is None
    assert np.all(np.isfinite(answer["eye_mm"])) and answer["eye_mm"][2] > 0
    light = answer["light"]
    assert np.all(np.isfinite(light["direction"] + light["rgb_linear"])) and np.isfinite(light["solid_angle_sr"])


def test_a_frame_time_that_goes_backwards_falls_back_to_the_trackers_clock(srv):
    data = (FRAMES / "webcam-head-centre.jpg").read_bytes()
    for t in ("5", "-1e9", "nan"):
        status, _, body = request(srv, "POST", "/api/frame", body=data, headers={"X-Frame-Time": t})
        assert status == 200, body
    assert request(srv, "POST", "/api/frame", body=data, headers={"X-Frame-Time": "soon"})[0] == 400


def test_a_body_that_is_not_an_image_is_a_400_with_one_line(srv):
    jpeg = (FRAMES / "webcam-head-centre.jpg").read_bytes()
    for body in (b"", b"garbage" * 100, jpeg[:200], b"\x89PNG\r\n\x1a\n" + b"\0" * 50, json.dumps({"a": 1}).encode()):
        status, _, answer = request(srv, "POST", "/api/frame", body=body)
        assert status == 400, body[:20]
        assert one_line(answer).startswith("frame:")


# ----------------------------------------------------------------------------------------------
# inks, saving
# ----------------------------------------------------------------------------------------------


def test_changing_roughness_changes_the_roughness_layer_and_the_scene_version(work):
    before = work.scene()
    status, scene = post_json(work, "/api/inks", {"inks": {"Gold": {"roughness": 0.5}}})
    assert status == 200
    assert scene["version"] == before["version"] + 1
    assert scene["inks"]["Gold"]["roughness"] == 0.5 and scene["inks"]["Gold"]["metal_fraction"] == 0.7
    h, w = scene["height"], scene["width"]
    rough = f16(request(work, "GET", "/api/layer/roughness")[2], (h, w)).reshape(-1)
    index = work.static.gloss.index
    assert np.all(rough[index] == np.float16(0.5))
    assert scene["face_size"] == render.face_size_for(work.static.gloss) == 16  # r 0.5 needs only 4: the floor
    # separations off: no metal left in the layers
    status, scene = post_json(work, "/api/inks", {"separations": {"Gold": False}})
    assert status == 200 and scene["separations_on"]["Gold"] is False and scene["metal_fraction_of_page"] == 0
    f0m = f16(request(work, "GET", "/api/layer/f0_metallic")[2], (h, w, 4))
    assert np.all(f0m == 0)
    status, scene = post_json(work, "/api/inks", {"separations": {"Gold": True}})
    assert scene["metal_fraction_of_page"] == pytest.approx(before["metal_fraction_of_page"])
    assert scene["inks"]["Gold"]["roughness"] == 0.5  # overrides persist until changed
    for bad in ({"inks": {"Gold": {"roughness": 2}}}, {"inks": {"Gold": {"f0": [1, 2]}}},
                {"inks": {"Black": {"roughness": 0.3}}}, {"inks": {"Silver": {"roughness": 0.3}}},
                {"inks": {"Gold": {"shine": 1}}}, {"separations": {"Gold": "off"}}, {"separations": {"Pink": False}}):
        status, message = post_json(work, "/api/inks", bad)
        assert status == 400, bad
        assert "\n" not in message.strip()
    assert request(work, "POST", "/api/inks", body=b"{not json")[0] == 400
    assert work.scene()["version"] == scene["version"]  # refused requests change nothing


def test_saved_inks_read_back_as_an_ink_library(work):
    from inkproof.inks import InkLibrary

    status, scene = post_json(work, "/api/inks", {"inks": {"Gold": {"roughness": 0.35, "f0": [0.9, 0.8, 0.3],
                                                                    "metal_fraction": 0.6}}})
    assert status == 200
    status, answer = post_json(work, "/api/save-inks", {})
    path = Path(answer["path"])
    assert status == 200 and path.parent == Path(work.out_dir) and path.suffix == ".toml"
    shipped = InkLibrary.load().find("Gold")
    gold = InkLibrary.load([path]).find("Gold")
    assert (gold.roughness, gold.metal_f0, gold.metal_fraction) == (0.35, (0.9, 0.8, 0.3), 0.6)
    assert gold.lab_d50 == shipped.lab_d50 and gold.kind == "metallic"  # key by key: the rest kept
    status, again = post_json(work, "/api/save-inks", {})
    assert again["path"] != answer["path"]  # never overwrites an earlier file


def test_a_saved_proof_records_the_eye_and_the_environment(work):
    from inkproof.output import read_settings

    status, answer = post_json(work, "/api/save-proof", {"eye_mm": [-150, 80, 500], "environment": "preset:studio",
                                                         "clamp": "clip"})
    assert status == 200, answer
    path = Path(answer["path"])
    assert path.parent == Path(work.out_dir) and path.suffix == ".png"
    settings = read_settings(path)
    assert settings["eye_mm"] == [-150.0, 80.0, 500.0]
    assert settings["environment"].startswith("preset studio")
    assert settings["clamp"] == "clip" and settings["view_model"] == "per-pixel"
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    scene = work.scene()
    assert image.shape == (scene["height"], scene["width"], 3)
    # the webcam environment: from a frame sent with the request
    frame = (FRAMES / "webcam-head-centre.jpg").read_bytes()
    import base64
    status, answer = post_json(work, "/api/save-proof", {"eye_mm": [0, 0, 600], "environment": "webcam",
                                                         "frame": base64.b64encode(frame).decode()})
    assert status == 200, answer
    settings = read_settings(answer["path"])
    assert settings["environment"].startswith("webcam frame 640x480") and settings["eye_mm"] == [0.0, 0.0, 600.0]
    assert not [p for p in Path(work.out_dir).iterdir() if p.name.startswith(".")]  # no temporaries left
    for bad in ({"eye_mm": [0, 0, -5], "environment": "preset:studio"}, {"eye_mm": [0, 0], "environment": "studio"},
                {"environment": "preset:mars"}, {"environment": "uploaded"}, {"clamp": "soft"}):
        assert post_json(work, "/api/save-proof", bad)[0] == 400, bad


def test_reports_are_kept_for_the_tests_that_wait_for_them(srv):
    assert post_json(srv, "/api/report", {"name": "timing", "fps": 59.5})[0] == 200
    assert srv.wait_report("timing", 5) == {"name": "timing", "fps": 59.5}
    pixels = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    status, _, _ = request(srv, "POST", "/api/report-pixels?name=readback&width=3&height=2", body=pixels.tobytes())
    assert status == 200
    np.testing.assert_array_equal(srv.wait_pixels("readback", 5), pixels)
    assert request(srv, "POST", "/api/report-pixels?name=bad&width=3&height=3", body=pixels.tobytes())[0] == 400
    assert post_json(srv, "/api/report", {"fps": 1})[0] == 400
    with pytest.raises(TimeoutError):
        srv.wait_report("never", 0.05)
    for i in range(40):
        post_json(srv, "/api/report", {"name": f"r{i}"})
    assert len(srv.reports) == 32 and "r39" in srv.reports and "r0" not in srv.reports


# ----------------------------------------------------------------------------------------------
# the command
# ----------------------------------------------------------------------------------------------


def test_inkproof_view_serves_the_job_and_exits_cleanly_on_ctrl_c(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "inkproof", "view", str(CARD), "--no-open", "--port", "0",
                             "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    try:
        line = proc.stdout.readline()
        m = re.fullmatch(r"inkproof view: serving (.+) at (http://127\.0\.0\.1:(\d+)/\?token=(\S+)) "
                         r"\(Ctrl-C to stop\)\n", line)
        assert m, line + proc.stderr.read() if proc.poll() is not None else line
        port, token = int(m.group(3)), m.group(4)
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("GET", f"/api/scene?token={token}")
        r = conn.getresponse()
        scene = json.loads(r.read())
        conn.close()
        assert r.status == 200 and scene["job"] == "card.tif" and scene["webcam"] is True
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert proc.stderr.read() == ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()


def test_inkproof_view_of_a_missing_job_exits_2_with_one_line(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    status = cli.main(["view", str(tmp_path / "nope.tif"), "--no-open"], stdout=out, stderr=err)
    assert status == 2 and out.getvalue() == ""
    assert err.getvalue().count("\n") == 1 and "nope.tif" in err.getvalue() and "no such file" in err.getvalue()
    err = io.StringIO()
    assert cli.main(["view", str(CARD), "--no-open", "--webcam", "0"], stdout=out, stderr=err) == 2
    assert err.getvalue().count("\n") == 1
