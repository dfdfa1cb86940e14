"""Technical and finishing separations are not inks: die lines, dimensions, white, varnish, foil,
emboss — named as separations or drawn in ISO 19593-1 processing-step groups — are taken out of the
job before inks are resolved, die lines are drawn over the proof (``--no-marks`` off), preflight
lists them and leaves them (and the registration colour /All) out of TAC."""

import io
import json
from pathlib import Path

import numpy as np
import pytest
import tifffile
from PIL import Image

from inkproof.cli import ExitStatus, main
from pdf_pages import stream_object, write_objects  # tests/pdf_pages.py
from inkproof.io import read_job
from inkproof.io.photoshop import build_image_resources
from inkproof.job import PROCESS_INKS, SpotHint
from inkproof.marks import MARK_COLOURS
from inkproof.output import read_settings
from inkproof.separations import classify_name, classify_step

pymupdf = pytest.importorskip("pymupdf", reason="PDF input needs PyMuPDF (pip install pymupdf)")

GOLD = SpotHint("Lab", (72.0, 6.0, 48.0), 1.0)
DIE = SpotHint("Lab", (50.0, 80.0, 0.0), 1.0)
#: Output code tolerance between the whole-page and the banded proof (tests/test_stream.py: the
#: device link's ΔE00 ≤ 0.18 moves a code by at most 2).
CODE_TOL = 2


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def rgb(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), np.int16)


# ----------------------------------------------------------------------------------------------
# Classification


@pytest.mark.parametrize("name, kind, role", [
    ("Die Cut", "technical", "cutting"), ("CutContour", "technical", "cutting"), ("Cutting", "technical", "cutting"),
    ("Stanze", "technical", "cutting"), ("Stanzkontur", "technical", "cutting"), ("Dieline", "technical", "cutting"),
    ("Rillung", "technical", "creasing"), ("Crease", "technical", "creasing"), ("Perf", "technical", "perforating"),
    ("PerfCutContour", "technical", "perforating"), ("Dimensions", "technical", "dimensions"),
    ("Annotation", "technical", "annotation"), ("Legend", "technical", "legend"),
    ("Positions", "technical", "positions"), ("All", "technical", "registration"),
    ("Registration (All)", "technical", "registration"),
    ("White", "finishing", "white"), ("Weiß", "finishing", "white"), ("Deckweiß", "finishing", "white"),
    ("Blanc", "finishing", "white"), ("Varnish", "finishing", "varnish"), ("Lack", "finishing", "varnish"),
    ("UV-Lack", "finishing", "varnish"), ("Glanzlack", "finishing", "varnish"), ("Vernis", "finishing", "varnish"),
    ("Spot UV", "finishing", "varnish"), ("Foil", "finishing", "foil"), ("Folie", "finishing", "foil"),
    ("Hot foil", "finishing", "foil"), ("Emboss", "finishing", "emboss"), ("Prägung", "finishing", "emboss"),
    ("Deboss", "finishing", "deboss"), ("Primer", "finishing", "primer"),
])
def test_technical_and_finishing_names_are_classified(name, kind, role):
    cls = classify_name(name)
    assert (cls.kind, cls.role) == (kind, role)
    assert repr(name) in cls.reason


@pytest.mark.parametrize("name", ["Cyan", "Black", "Gold", "Silver", "PANTONE 871 C", "PANTONE Warm White",
                                  "Gold Foil", "Silver foil", "Red", "Original", "PrCyan", "UV Blue", "Slug Only",
                                  "Lack Rot", "Cutty Sark Green"])
def test_inks_stay_inks(name):
    """Black is no varnish ('lack'); a foil with a colour word is a metallic ink; a colour named
    after a finish word plus other words (PANTONE Warm White) is an ink."""
    assert classify_name(name).kind == "ink"


@pytest.mark.parametrize("group, step_type, kind, role", [
    ("Structural", "Cutting", "technical", "cutting"), ("Structural", "PartialCutting", "technical", "cutting"),
    ("Structural", "Creasing", "technical", "creasing"), ("Structural", "Perforating", "technical", "perforating"),
    ("Structural", "Bleed", "technical", "bleed"), ("Dimensions", None, "technical", "dimensions"),
    ("Legend", None, "technical", "legend"), ("Positions", "Drilling", "technical", "positions"),
    ("Positions", "FoilStamping", "finishing", "foil"), ("Positions", "ColdFoilStamping", "finishing", "foil"),
    ("Positions", "Embossing", "finishing", "emboss"), ("Positions", "Debossing", "finishing", "deboss"),
    ("White", None, "finishing", "white"), ("Varnish", None, "finishing", "varnish"),
    ("Primer", None, "finishing", "primer"), ("Braille", None, "finishing", "braille"),
    ("FoilStamping", None, "finishing", "foil"), ("Embossing", None, "finishing", "emboss"),
    ("SomethingNew", None, "technical", "processing step"),
])
def test_iso_19593_steps_are_classified(group, step_type, kind, role):
    cls = classify_step(group, step_type)
    assert (cls.kind, cls.role) == (kind, role)
    assert cls.reason.startswith("ISO 19593-1 step " + group)


# ----------------------------------------------------------------------------------------------
# A TIFF with a "Die Cut" spot channel

H, W = 120, 160
LINE = (slice(20, 22), slice(10, 150))  # a 2 px die line across the gold panel


def write_die_cut_tiff(path: Path) -> Path:
    """CMYK + Gold + Die Cut (Photoshop polarity: stored 255 = no ink)."""
    planes = np.zeros((6, H, W), np.uint8)
    planes[0, 60:100, 20:140] = 128                      # cyan panel
    planes[4] = 255
    planes[4, 10:50, 10:150] = 0                         # gold panel (solid), under the die line
    planes[5] = 255
    planes[5][LINE] = 0                                  # the die line
    planes[5, 30:110, 80:82] = 0                         # and a vertical one over cyan and paper
    block = build_image_resources(["Gold", "Die Cut"], [GOLD, DIE])
    tifffile.imwrite(path, np.moveaxis(planes, 0, -1), photometric="separated",
                     extrasamples=["unspecified"] * 2, extratags=[(34377, "B", len(block), block, True)],
                     resolution=(300, 300), rowsperstrip=16, metadata=None)
    return path


@pytest.fixture(scope="module")
def die_tiff(tmp_path_factory):
    return write_die_cut_tiff(tmp_path_factory.mktemp("tiff") / "carton.tif")


def test_die_cut_channel_is_not_an_ink(die_tiff):
    job = read_job(die_tiff)
    assert job.names == PROCESS_INKS + ("Gold",)
    assert [t.name for t in job.technical] == ["Die Cut"] and job.finishes == ()
    assert job.technical[0].cls.role == "cutting"
    assert job.technical[0].coverage[LINE].min() == 1.0 and job.technical[0].coverage[0].max() == 0.0
    assert any("'Die Cut' is a technical plane (cutting" in n for n in job.notes)


@pytest.mark.parametrize("stream", ["never", "always"])
def test_die_line_is_drawn_over_the_proof_and_gone_with_no_marks(die_tiff, tmp_path, stream):
    marked, plain = tmp_path / "marked.png", tmp_path / "plain.png"
    for target, extra in ((marked, ()), (plain, ("--no-marks",))):
        code, out, err = run("proof", die_tiff, "-o", target, "--env", "studio", "--stream", stream, *extra)
        assert code == ExitStatus.OK, err
        assert "inks Cyan, Magenta, Yellow, Black, Gold, not inked Die Cut, metallic" in out
    a, b = rgb(marked), rgb(plain)
    line = np.zeros((H, W), bool)
    line[LINE] = True
    line[30:110, 80:82] = True
    changed = np.abs(a - b).max(axis=-1) > 0
    assert changed[line].mean() > 0.95          # the line is drawn where the plane is …
    assert not changed[~line].any()             # … and nowhere else
    red = np.asarray(MARK_COLOURS["cutting"]) * 255
    assert np.abs(a[line].mean(axis=0) - red).max() < 0.15 * 255  # 90 % opaque red over gold/cyan/paper
    settings = read_settings(marked)
    assert settings["separations"] == list(PROCESS_INKS) + ["Gold"]
    assert [(t["name"], t["class"], t["role"]) for t in settings["not_inked"]] == [("Die Cut", "technical", "cutting")]
    assert settings["marks"] == "drawn" and read_settings(plain)["marks"] == "off (--no-marks)"


def test_no_marks_proof_equals_the_job_without_the_die_line(die_tiff, tmp_path):
    """The die line changes nothing of the ink proof: with --no-marks the proof is the one of the
    same artwork with no die-line channel at all."""
    planes = np.moveaxis(tifffile.imread(die_tiff), -1, 0)[:5]
    block = build_image_resources(["Gold"], [GOLD])
    bare = tmp_path / "bare.tif"
    tifffile.imwrite(bare, np.moveaxis(planes, 0, -1), photometric="separated", extrasamples=["unspecified"],
                     extratags=[(34377, "B", len(block), block, True)], resolution=(300, 300), metadata=None)
    for name, path in (("a.png", die_tiff), ("b.png", bare)):
        assert run("proof", path, "-o", tmp_path / name, "--env", "studio", "--no-marks")[0] == 0
    np.testing.assert_array_equal(rgb(tmp_path / "a.png"), rgb(tmp_path / "b.png"))


# ----------------------------------------------------------------------------------------------
# PDFs: ISO 19593 steps in optional-content groups, a Varnish separation, /All marks


def write_pdf(path: Path, content: str, *, ocgs=(), colorspaces: dict | None = None,
              media=(0, 0, 200, 150), state: str = "ON") -> Path:
    """One page painting ``content``; ``ocgs``: (resource name, /Name, GTS group, GTS type) each an
    optional-content group listed in /OCProperties (``state`` ON or OFF by default) and in the page's
    /Properties."""
    objs = ["<< /Type /Catalog /Pages 2 0 R {ocp} >>", "<< /Type /Pages /Kids [3 0 R] /Count 1 >>", None, None]
    refs = []
    for res, label, group, step_type in ocgs:
        meta = f"/GTS_ProcStepsGroup /{group}" + (f" /GTS_ProcStepsType /{step_type}" if step_type else "")
        objs.append(f"<< /Type /OCG /Name ({label}) /GTS_Metadata << {meta} >> >>")
        refs.append((res, len(objs)))
    arr = " ".join(f"{n} 0 R" for _, n in refs)
    objs[0] = objs[0].format(ocp=f"/OCProperties << /OCGs [{arr}] /D << /{state} [{arr}] /Order [{arr}] >> >>"
                             if refs else "")
    cs = "".join(f"/{k} {v} " for k, v in (colorspaces or {}).items())
    props = "".join(f"/{res} {n} 0 R " for res, n in refs)
    objs[2] = (f"<< /Type /Page /Parent 2 0 R /MediaBox [{' '.join(map(str, media))}] /Contents 4 0 R "
               f"/Resources << /ColorSpace << {cs}>> /Properties << {props}>> "
               "/ExtGState << /OP << /OP true /op true /OPM 1 >> >> >> >>")
    objs[3] = stream_object(content.encode("latin-1"))
    return write_objects(path, [o if isinstance(o, bytes) else o.encode("latin-1") for o in objs])


def separation(name: str, cmyk: str) -> str:
    return f"[/Separation /{name} /DeviceCMYK << /FunctionType 2 /Domain [0 1] /C0 [0 0 0 0] /C1 [{cmyk}] /N 1 >>]"


#: Yellow panel, gold overprinting it (200 % where both are), varnish overprinting both, as
#: packaging files set finishing plates.
ART = "q 0 0 1 0 k 20 20 160 110 re f Q\nq /OP gs /Gold cs 1 scn 40 40 60 40 re f Q\n"
#: The die line (Structural/Cutting) and a crease (Structural/Creasing), each in its step group,
#: stroked in 100 % magenta — which must print nowhere.
STEPS = ("/OC /Cut BDC q 2 w 0 1 0 0 K 10 10 180 130 re S Q EMC\n"
         "/OC /Crease BDC q 2 w 0 1 0 0 K 100 10 m 100 140 l S Q EMC\n")
VARNISH = "q /OP gs /Var cs 1 scn 120 60 40 40 re f Q\n"
OCGS = (("Cut", "Die line", "Structural", "Cutting"), ("Crease", "Crease", "Structural", "Creasing"))
SPACES = {"Gold": separation("Gold", "0 0.15 0.6 0.25"), "Var": separation("Varnish", "0 0 0 0.1")}
DPI = 72


@pytest.fixture(scope="module")
def carton(tmp_path_factory):
    d = tmp_path_factory.mktemp("pdf")
    return {"steps": write_pdf(d / "carton.pdf", ART + STEPS + VARNISH, ocgs=OCGS, colorspaces=SPACES),
            "bare": write_pdf(d / "bare.pdf", ART, colorspaces=SPACES)}


def _cut_mask(shape) -> np.ndarray:
    """Where the die line and crease lie (points = pixels at 72 dpi, y down; 2 pt wide + antialiasing)."""
    m = np.zeros(shape, bool)
    h = shape[0]
    for x0, y0, x1, y1 in ((10, 10, 190, 140),):
        m[h - y1 - 2:h - y1 + 2, x0 - 2:x1 + 2] = True
        m[h - y0 - 2:h - y0 + 2, x0 - 2:x1 + 2] = True
        m[h - y1 - 2:h - y0 + 2, x0 - 2:x0 + 2] = True
        m[h - y1 - 2:h - y0 + 2, x1 - 2:x1 + 2] = True
    m[h - 140 - 2:h - 10 + 2, 98:102] = True
    return m


@pytest.mark.parametrize("engine", ["mupdf", "gs"])
def test_step_groups_and_varnish_are_not_inked(carton, engine):
    job = read_job(carton["steps"], dpi=DPI, pdf_engine=engine)
    bare = read_job(carton["bare"], dpi=DPI, pdf_engine=engine)
    assert job.names == PROCESS_INKS + ("Gold",)
    for name in job.names:  # the ink plates are the artwork's, bit for bit: steps hidden, varnish apart
        np.testing.assert_array_equal(job.coverage(name), bare.coverage(name), err_msg=name)
    assert [t.name for t in job.finishes] == ["Varnish"] and job.finishes[0].cls.role == "varnish"
    assert job.finishes[0].coverage.max() == 1.0
    assert [(t.name, t.cls.role, t.source) for t in job.technical] == [
        ("Die line (Structural/Cutting)", "cutting", "iso19593"), ("Crease (Structural/Creasing)", "creasing", "iso19593")]
    cut = job.technical[0].coverage
    assert cut.max() == 1.0 and not (cut > 0)[~_cut_mask(cut.shape)].any()
    assert any("'Die line (Structural/Cutting)' is a technical plane (cutting" in n for n in job.notes)


@pytest.mark.parametrize("engine", ["mupdf", "gs"])
def test_step_groups_off_by_default_are_still_read_as_planes(tmp_path, engine):
    """Tools often write the step groups OFF in the default configuration (viewers then hide them):
    the ink proof is the same, and each group is still read as its plane."""
    die_only = STEPS.splitlines()[0] + "\n"  # one group alone: the case of a file with a die line only
    off = write_pdf(tmp_path / "off.pdf", ART + die_only, ocgs=OCGS[:1], colorspaces=SPACES, state="OFF")
    on = write_pdf(tmp_path / "on.pdf", ART + die_only, ocgs=OCGS[:1], colorspaces=SPACES)
    job = read_job(off, dpi=DPI, pdf_engine=engine)
    ref = read_job(on, dpi=DPI, pdf_engine=engine)
    assert job.names == ref.names and [t.name for t in ref.technical] == ["Die line (Structural/Cutting)"]
    for name in job.names:
        np.testing.assert_array_equal(job.coverage(name), ref.coverage(name), err_msg=name)
    assert [t.name for t in job.technical] == [t.name for t in ref.technical]
    for a, b in zip(job.technical, ref.technical):
        np.testing.assert_array_equal(a.coverage, b.coverage, err_msg=a.name)


def test_step_planes_agree_between_engines_whole_and_banded(carton):
    """MuPDF and Ghostscript draw the die line on the same pixels, and the banded reader's step
    planes are the whole-page reader's. Ghostscript's lines are a pixel wider: it paints every pixel
    a path touches (the PostScript fill rule; a 2 pt stroke at 72 dpi is 3 px there, 2 px in MuPDF)."""
    from inkproof.io.pdf import open_pdf_page

    planes = {}
    for engine in ("mupdf", "gs"):
        whole = {t.name: t.coverage for t in read_job(carton["steps"], dpi=DPI, pdf_engine=engine).technical}
        with open_pdf_page(carton["steps"], dpi=DPI, engine=engine) as pages:
            assert [n for n, _, _ in pages.not_inked] == ["Varnish", *whole]
            banded = np.concatenate([raw for _, raw in pages.bands(pages.band_rows(1 << 20))])
        for name, _, channel in pages.not_inked[1:]:
            np.testing.assert_array_equal(banded[..., channel] / np.float32(255), whole[name], err_msg=name)
        planes[engine] = whole
    for name in planes["mupdf"]:
        a, b = planes["mupdf"][name] >= 0.5, planes["gs"][name] >= 0.5
        assert (a & b).sum() >= 0.95 * a.sum() and a.sum() <= b.sum() <= 2 * a.sum(), name


def test_step_lines_drawn_whole_and_banded_alike_and_gone_with_no_marks(carton, tmp_path):
    outs = {}
    never = ("--stream", "never")
    for key, args in {"whole": never, "banded": ("--stream", "always"), "plain": ("--no-marks", *never),
                      "bare": never}.items():
        src = carton["bare"] if key == "bare" else carton["steps"]
        code, _, err = run("proof", src, "-o", tmp_path / f"{key}.png", "--env", "studio", "--dpi", DPI,
                           "--bloom", "0", *args)
        assert code == ExitStatus.OK, err
        outs[key] = rgb(tmp_path / f"{key}.png")
    assert np.abs(outs["whole"] - outs["banded"]).max() <= CODE_TOL
    np.testing.assert_array_equal(outs["plain"], outs["bare"])  # without marks: the artwork alone
    drawn = np.abs(outs["whole"] - outs["bare"]).max(axis=-1) > 0
    mask = _cut_mask(drawn.shape)
    assert drawn.any() and not drawn[~mask].any()
    h = drawn.shape[0]
    crease = drawn[h - 130:h - 20, 99:101]   # the crease, away from the die line: dashed
    assert 0.3 < crease.mean() < 0.7
    blue = outs["whole"][h - 130:h - 20, 99:101][crease]
    assert (blue[:, 2] > blue[:, 0] + 100).all()  # blue, not the die line's red
    settings = read_settings(tmp_path / "whole.png")
    assert {t["name"] for t in settings["not_inked"]} == {"Die line (Structural/Cutting)",
                                                         "Crease (Structural/Creasing)", "Varnish"}


#: Crop/registration marks in /All at the four corners of a page with Gold: 500 % where they are.
MARKS = "".join(f"q /All cs 1 scn {x} {y} 12 12 re f Q\n" for x, y in ((2, 2), (186, 2), (2, 136), (186, 136)))


@pytest.fixture(scope="module")
def marked(tmp_path_factory):
    d = tmp_path_factory.mktemp("marks")
    spaces = dict(SPACES, All=separation("All", "1 1 1 1"))
    return write_pdf(d / "marks.pdf", ART + STEPS + VARNISH + MARKS, ocgs=OCGS, colorspaces=spaces)


def _preflight(*argv):
    from inkproof.preflight import run_preflight
    out, err = io.StringIO(), io.StringIO()
    code = run_preflight([str(a) for a in argv[:1]], stdout=out, stderr=err, dpi=150, **(argv[1] if len(argv) > 1 else {}))
    return code, out.getvalue(), err.getvalue()


def test_preflight_tac_leaves_out_registration_marks_and_technical_planes(marked, tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    from inkproof.preflight import schema_path

    job = read_job(marked, dpi=DPI)
    assert job.coverage("Gold")[-12:-4, 4:12].min() == 1.0  # the proof still prints /All on every plate
    target = tmp_path / "report.json"
    _preflight(marked, {"fmt": "json", "output": str(target)})
    report = json.loads(target.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator(json.loads(schema_path().read_text(encoding="utf-8"))).validate(report)
    tac = [f for f in report["findings"] if f["id"] == "tac"]
    assert [f["severity"] for f in tac] == ["info"]
    assert tac[0]["value"] == pytest.approx(200.0, abs=1.0)  # yellow + gold: marks and die lines not counted
    listed = {(t["name"], t["class"], t["role"], t["from"]) for t in report["job"]["not_inked"]}
    assert listed == {("Registration (All)", "technical", "registration", "separation"),
                      ("Varnish", "finishing", "varnish", "separation"),
                      ("Die line (Structural/Cutting)", "technical", "cutting", "iso19593"),
                      ("Crease (Structural/Creasing)", "technical", "creasing", "iso19593")}
    assert sorted(f["inks"][0] for f in report["findings"] if f["id"] == "not-inked") == sorted(t[0] for t in listed)
    assert "Varnish" not in report["job"]["separations"]
    assert not [f for f in report["findings"] if f["id"] == "unknown-spot"]


def test_preflight_lists_not_inked_planes_in_the_summary(marked):
    code, out, _ = _preflight(marked)
    assert "listed, not inked: " in out and "Varnish (finishing, varnish)" in out
    assert "Die line (Structural/Cutting) (technical, cutting)" in out


def test_preflight_tac_of_a_tiff_leaves_out_its_die_cut_channel(die_tiff):
    from inkproof.preflight import preflight_file

    result = preflight_file(die_tiff)
    tac = [f for f in result.pages[0].findings if f.id == "tac"][0]
    assert tac.value == pytest.approx(100.0, abs=0.5)  # solid gold under the die line: 100 %, not 200 %


def test_live_viewer_layers_carry_the_die_line_unless_marks_are_off(die_tiff):
    from inkproof import render
    from inkproof.web import layers as L

    job = L.resample_job(read_job(die_tiff), view_dpi=150)  # the viewer's resolution: planes resampled alike
    assert [t.name for t in job.technical] == ["Die Cut"] and job.technical[0].coverage.shape == job.shape
    drawn = L.layer_arrays(render.prepare(job, render.RenderSettings()))["diffuse"].astype(np.float32)
    plain = L.layer_arrays(render.prepare(job, render.RenderSettings(marks=False)))["diffuse"].astype(np.float32)
    line = job.technical[0].coverage >= 0.5
    assert line.any()
    red = drawn[line][:, :3]
    assert (red[:, 0] > 0.85).all() and (red[:, 1:] < 0.1 + 0.1 * plain[line][:, 1:3]).all()
    np.testing.assert_array_equal(drawn[job.technical[0].coverage == 0], plain[job.technical[0].coverage == 0])
    off = L.without_separations(job, ["Gold"])  # switching an ink off keeps the die line
    assert [t.name for t in off.technical] == ["Die Cut"]
