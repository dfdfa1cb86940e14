"""Inks resolved from the job (issue 13, item 1): the ink library and --inks first, then the file's
own colour — a PDF colorant's alternate (its tint transform evaluated by MuPDF) or Photoshop's
DisplayInfo — then metallic names; only an ink nothing defines is an error. And the engine
fallback (item 6): a spot MuPDF would paint in CMYK makes the page be drawn by Ghostscript.

Every PDF here is written by ``tests/test_io_pdf.PdfBuilder``; the reference colours come from
Ghostscript's own composite render of the same page through the same press profile.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from inkproof import render
from inkproof.cli import main
from inkproof.color import icc
from inkproof.errors import InkError
from inkproof.inks import InkLibrary, classify, metal_family
from inkproof.io.pdf import read_pdf
from inkproof.job import Job, Separation, SpotHint
from test_io_pdf import PdfBuilder, separation

pytest.importorskip("pymupdf", reason="PDF input needs PyMuPDF")
needs_gs = pytest.mark.skipif(shutil.which("gs") is None, reason="Ghostscript (apt-get install ghostscript)")

FOGRA39 = Path(__file__).resolve().parent.parent / "profiles" / "press" / "FOGRA39.icc"
#: ΔE00 between an alternate as the proof shows it and Ghostscript's composite render of the same
#: patch through FOGRA39 (relative colorimetric both ways), read back through FOGRA39: the press
#: profile's Lab → CMYK → Lab round trip and 8-bit CMYK (measured at 36 dpi, Ghostscript 10.00:
#: Lab 0.78, DeviceCMYK 0.05, DeviceRGB 1.05, ICCBased sRGB 1.26, the CMYK ink's 50 % tint 0.12).
GS_DE00_TOL = 1.5


def run(*argv):
    import io
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def lab_alt(name: str, lab: str) -> str:
    return (f"[/Separation /{name} [/Lab << /WhitePoint [0.9642 1 0.8249] /Range [-128 127 -128 127] >>] "
            f"<< /FunctionType 2 /Domain [0 1] /C0 [100 0 0] /C1 [{lab}] /N 1 >>]")


def rgb_alt(name: str, rgb: str) -> str:
    return f"[/Separation /{name} /DeviceRGB << /FunctionType 2 /Domain [0 1] /C0 [1 1 1] /C1 [{rgb}] /N 1 >>]"


def srgb_icc() -> bytes:
    from PIL import ImageCms
    return ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()


#: patch colours: Separation name → (colour space, PDF values of the solid)
PATCHES = {"LabInk": ("Lab", "60 30 20"), "CmykInk": ("CMYK", "0.1 0.6 0.2 0.05"),
           "RgbInk": ("RGB", "0.25 0.5 0.7"), "IccInk": ("ICC", "0.7 0.45 0.2")}


@pytest.fixture(scope="module")
def alt_pdf(tmp_path_factory) -> Path:
    """Four patches, one spot each, with a Lab, DeviceCMYK, DeviceRGB and ICCBased (sRGB) alternate."""
    b = PdfBuilder()
    icc_obj = b.stream(srgb_icc(), "/N 3")
    spaces = {"A": lab_alt("LabInk", PATCHES["LabInk"][1]), "B": separation("CmykInk", PATCHES["CmykInk"][1]),
              "C": rgb_alt("RgbInk", PATCHES["RgbInk"][1]),
              "D": f"[/Separation /IccInk [/ICCBased {icc_obj} 0 R] << /FunctionType 2 /Domain [0 1] "
                   f"/C0 [1 1 1] /C1 [{PATCHES['IccInk'][1]}] /N 1 >>]"}
    content = "".join(f"q /{k} cs 1 scn {10 + 70 * i} 10 60 60 re f Q\n" for i, k in enumerate("ABCD"))
    content += "q /B cs 0.5 scn 10 75 60 20 re f Q\n"  # a 50 % tint of the CMYK-alternate ink
    b.page(content, colorspaces=spaces, media=(0, 0, 300, 100))
    return b.write(tmp_path_factory.mktemp("alt") / "alternates.pdf")


def patch(arr, i: int, dpi: float, y_pt: float = 40.0):
    """The value of patch ``i`` (centre) of ``alt_pdf`` in a raster of the page at ``dpi``."""
    s = dpi / 72.0
    return arr[int((100 - y_pt) * s), int((40 + 70 * i) * s)]


def de00(a, b) -> float:
    import colour
    return float(colour.delta_E(np.asarray(a, float), np.asarray(b, float), method="CIE 2000"))


class TestPdfAlternates:
    def test_each_spot_carries_its_alternate_as_mupdf_evaluates_it(self, alt_pdf):
        job = read_pdf(alt_pdf, dpi=36, box="media")[0]
        hints = {s.name: s.hint for s in job.spots}
        assert set(hints) == set(PATCHES)
        assert hints["LabInk"].color_space == "Lab"
        assert np.allclose(hints["LabInk"].values, (60, 30, 20), atol=0.5)  # ICC Lab 8-bit a/b encoding
        assert hints["CmykInk"].color_space == "CMYK"
        assert np.allclose(hints["CmykInk"].values, (0.1, 0.6, 0.2, 0.05), atol=1e-6)
        assert hints["RgbInk"].color_space == "RGB" and np.allclose(hints["RgbInk"].values, (0.25, 0.5, 0.7), atol=1e-6)
        assert hints["IccInk"].color_space == "Lab" and "ICCBased" in hints["IccInk"].description
        # along the tint: the type 2 function's straight line, 0 → no ink, 1 → the solid
        levels = dict(hints["CmykInk"].tints)
        assert np.allclose(levels[0.5], (0.05, 0.3, 0.1, 0.025), atol=1e-6) and levels[0.0] == (0, 0, 0, 0)
        assert all(h.source == "file alternate" for h in hints.values())

    def test_proof_without_an_ink_file_records_each_source(self, alt_pdf):
        job = read_pdf(alt_pdf, dpi=36, box="media")[0]
        static = render.prepare(job)
        rec = static.provenance["inks"]
        assert {n: rec[n]["source"] for n in PATCHES} == dict.fromkeys(PATCHES, "file alternate")
        assert rec["Cyan"]["source"] == "library"

    def test_icc_based_alternate_goes_through_its_profile(self, alt_pdf):
        job = read_pdf(alt_pdf, dpi=36, box="media")[0]
        from inkproof.color.spot import srgb_to_lab_d50
        got = job.separations[job.names.index("IccInk")].hint.values
        assert de00(got, srgb_to_lab_d50((0.7, 0.45, 0.2))) < 1.0  # LittleCMS sRGB vs colour-science sRGB

    @needs_gs
    def test_alternates_match_ghostscripts_render_through_the_same_profile(self, alt_pdf, tmp_path):
        """Ghostscript paints each spot with its alternate (composite CMYK device, FOGRA39 output
        profile, relative colorimetric); the proof's diffuse colour of each patch must match it."""
        import tifffile
        dpi = 36
        out = tmp_path / "gs.tif"
        subprocess.run(["gs", "-q", "-dSAFER", "-dBATCH", "-dNOPAUSE", "-sDEVICE=tiff32nc", f"-r{dpi}",
                        f"-sOutputICCProfile={FOGRA39}", f"-sDefaultCMYKProfile={FOGRA39}", "-dRenderIntent=1",
                        f"-sOutputFile={out}", str(alt_pdf)], check=True, capture_output=True, timeout=120)
        gs_cmyk = tifffile.imread(out).astype(np.float32) / 255.0
        job = read_pdf(alt_pdf, dpi=dpi, box="media")[0]
        static = render.prepare(job, render.RenderSettings(intent="relative"))
        press = icc.press_profile("FOGRA39")
        for i, name in enumerate(PATCHES):
            ref = icc.cmyk_to_lab(patch(gs_cmyk, i, dpi)[None, None], press, intent="relative").reshape(3)
            assert de00(patch(static.lab_d50, i, dpi), ref) <= GS_DE00_TOL, name
        ref = icc.cmyk_to_lab(patch(gs_cmyk, 0, dpi, 85.0)[None, None], press, intent="relative").reshape(3)
        assert de00(patch(static.lab_d50, 0, dpi, 85.0), ref) <= GS_DE00_TOL  # the 50 % tint: the tint curve


@pytest.fixture(scope="module")
def pantone_pdf(tmp_path_factory) -> Path:
    """PANTONE solids only: 485 C with a CMYK alternate, 286 C with a Lab one, 872 C (a metallic
    gold) with a CMYK alternate — and no ink file knows any of them."""
    b = PdfBuilder()
    b.page("q /A cs 1 scn 10 10 60 60 re f Q\nq /B cs 1 scn 80 10 60 60 re f Q\nq /C cs 1 scn 150 10 60 60 re f Q\n",
           colorspaces={"A": separation("PANTONE#20485#20C", "0 0.95 1 0"),
                        "B": lab_alt("PANTONE#20286#20C", "33 12 -62"),
                        "C": separation("PANTONE#20872#20C", "0.2 0.3 0.7 0.15")},
           media=(0, 0, 220, 80))
    return b.write(tmp_path_factory.mktemp("pantone") / "pantone.pdf")


class TestPantone:
    def test_pantone_solids_proof_without_an_ink_file_and_872_c_as_metal(self, pantone_pdf, tmp_path):
        out = tmp_path / "p.png"
        code, stdout, err = run("proof", str(pantone_pdf), "-o", str(out), "--env", "studio", "--eye", "0,0,500",
                                "--box", "media")
        assert code == 0, err
        m = re.search(r"metallic ([\d.]+) %", stdout)
        assert m and float(m[1]) > 10.0  # the 872 C patch (60 × 60 of 220 × 80 pt = 20 %)
        from PIL import Image
        settings = json.loads(Image.open(out).info["inkproof:settings"])
        inks = settings["inks"]
        assert inks["PANTONE 485 C"]["source"] == inks["PANTONE 286 C"]["source"] == "file alternate"
        assert inks["PANTONE 485 C"]["kind"] == "spot"
        metal = inks["PANTONE 872 C"]
        assert metal["kind"] == "metallic" and metal["source"] == "file alternate"
        assert "proofed as metal (gold model, from its name)" in metal["note"] and "matte" in metal["note"]
        notes = [l for l in err.splitlines() if l.startswith("inkproof: note: ")]
        assert len(notes) == 1 and "'PANTONE 872 C' is proofed as metal" in notes[0]  # and said on stderr

    def test_library_definition_wins_over_the_alternate(self, pantone_pdf, tmp_path):
        ink_file = tmp_path / "mine.toml"
        ink_file.write_text('["PANTONE 485 C"]\nlab_d50 = [50.0, 70.0, 55.0]\n')
        job = read_pdf(pantone_pdf, dpi=18, box="media")[0]
        lib = render.job_library(job, render.RenderSettings(ink_files=(str(ink_file),)))
        ink = lib.find("PANTONE 485 C")
        assert ink.source == "--inks" and ink.lab_d50 == (50.0, 70.0, 55.0)
        assert lib.find("PANTONE 286 C").source == "file alternate"

    def test_metallic_option_proofs_a_matte_alternate_as_metal(self, pantone_pdf):
        job = read_pdf(pantone_pdf, dpi=18, box="media")[0]
        lib = render.job_library(job, render.RenderSettings(metallic=("PANTONE 286 C",)))
        ink = lib.find("PANTONE 286 C")
        assert ink.is_metallic and "--metallic" in ink.note
        assert "silver model" in ink.note  # a blue: aluminium under a colour (metal_family_from_lab)
        assert ink.metal_f0 == InkLibrary.load().find("Silver").metal_f0


class TestMetallicNames:
    @pytest.mark.parametrize("name,family", [
        ("PANTONE 871 C", "gold"), ("PANTONE 872 U", "gold"), ("PANTONE 876 C", "copper"),
        ("PANTONE 877 C", "silver"), ("Gold", "gold"), ("Metallic Gold 2", "gold"), ("Goldfarbe", "gold"),
        ("Silber", "silver"), ("Kupfer", "copper"), ("Bronze", "copper"), ("Or", "gold"),
        ("Argent métallisé", "silver"), ("Cuivre", "copper"), ("Oro", "gold"), ("Plata", "silver"),
        ("Cobre", "copper"), ("Argento", "silver"), ("Rame", "copper"), ("Hot Foil", "silver"),
        ("Marigold", None), ("Goldenrod", None), ("Golden Yellow", None), ("Frame", None), ("Coral", None),
        ("Colorado Blue", None), ("PANTONE 485 C", None), ("PANTONE 8710 C", "silver"), ("Oregano", None)])
    def test_names_read_as_metal_or_not(self, name, family):
        assert metal_family(name) == family

    def test_unnamed_metal_series_take_their_family_from_the_colour(self):
        assert metal_family("PANTONE 10125 C", (70.0, 5.0, 40.0)) == "gold"     # hue ≈ 83°
        assert metal_family("PANTONE 8003 C", (55.0, 25.0, 22.0)) == "copper"   # hue ≈ 41°
        assert metal_family("Metallic", (60.0, 1.0, -1.0)) == "silver"

    def test_a_metal_name_with_no_colour_at_all_is_the_metal_model(self):
        lib = InkLibrary.load().for_job({"Rose Gold 9": None})
        ink = lib.find("Rose Gold 9")
        gold = InkLibrary.load().find("Gold")
        assert ink.source == "metal model" and ink.metal_f0 == gold.metal_f0 and ink.lab_d50 == gold.lab_d50


class TestErrorsAndHooks:
    def test_only_an_ink_with_neither_definition_nor_alternate_is_an_error(self, tmp_path):
        lib = InkLibrary.load().for_job({"Spot 1": None})
        with pytest.raises(InkError) as e:
            lib.resolve(["Spot 1"], source=tmp_path / "job.tif")
        msg = str(e.value)
        assert "'Spot 1'" in msg and "job.tif" in msg and "alternate" in msg and "--inks" in msg
        assert "\n" not in msg

    def test_technical_names_are_listed_not_inked(self):
        assert classify("Varnish") == "finishing" and classify("Cutting") == "technical"
        assert classify("Lackgrün") is None and classify("PANTONE 485 C") is None
        job = Job((Separation("Cyan", np.zeros((2, 2), np.float32)),
                   Separation("Varnish", np.ones((2, 2), np.float32))), (72.0, 72.0), Path("v.tif"))
        static = render.prepare(job)
        paper = icc.paper_lab(icc.press_profile("FOGRA39"))
        assert static.provenance["inks"]["Varnish"]["kind"] == "technical"
        assert np.allclose(static.lab_d50, paper, atol=1e-3)  # the varnish plate prints no colour

    def test_photoshop_display_colour_with_solidity_as_opacity(self):
        hint = SpotHint("Lab", (62.0, -20.0, 35.0), 0.4)
        ink = InkLibrary.load().for_job({"Leaf": hint}).find("Leaf")
        assert ink.source == "Photoshop display colour" and ink.lab_d50 == (62.0, -20.0, 35.0)
        assert ink.opacity == pytest.approx(0.4) and ink.kind == "spot"
        cmyk = InkLibrary.load().for_job({"Leaf": SpotHint("CMYK", (0.0, 0.0, 0.0, 1.0), 1.0)},
                                         press=icc.press_profile("FOGRA39")).find("Leaf")
        black = icc.cmyk_to_lab(np.array([[[0, 0, 0, 1.0]]], np.float32), icc.press_profile("FOGRA39")).reshape(3)
        assert np.allclose(cmyk.lab_d50, black, atol=1e-3)


def _tiff_with_spot(path: Path, name: str, hint: SpotHint | None):
    import tifffile
    from inkproof.io.photoshop import build_image_resources
    planes = np.zeros((40, 60, 5), np.uint8)
    planes[10:30, 10:50, 4] = 255
    block = build_image_resources([name], [hint] if hint else [])
    tifffile.imwrite(path, planes, photometric="separated", extrasamples=["unspecified"],
                     extratags=[(34377, "B", len(block), block, True)])
    return path


class TestTiffCli:
    def test_photoshop_metal_name_proofs_as_metal(self, tmp_path):
        job = _tiff_with_spot(tmp_path / "rose.tif", "Rose Gold 9", SpotHint("Lab", (60.0, 20.0, 20.0), 1.0))
        code, out, err = run("proof", str(job), "-o", str(tmp_path / "p.png"), "--env", "studio", "--eye", "0,0,500")
        assert code == 0, err
        assert float(re.search(r"metallic ([\d.]+) %", out)[1]) > 0

    def test_unknown_spot_without_display_colour_names_file_and_ink(self, tmp_path):
        job = _tiff_with_spot(tmp_path / "spot.tif", "Spot 1", None)
        target = tmp_path / "p.png"
        code, _, err = run("proof", str(job), "-o", str(target), "--env", "studio", "--eye", "0,0,500")
        assert code == 2 and "'Spot 1'" in err and "spot.tif" in err and err.count("\n") == 1
        assert not target.exists()

    def test_spot_names_on_a_named_file_warns_in_one_line(self, tmp_path):
        job = _tiff_with_spot(tmp_path / "g.tif", "Gold", None)
        code, _, err = run("proof", str(job), "-o", str(tmp_path / "p.png"), "--spot-names", "Gould",
                           "--env", "studio", "--eye", "0,0,500")
        assert code == 0
        lines = [l for l in err.splitlines() if "--spot-names" in l]
        assert len(lines) == 1 and "warning" in lines[0] and "Gould" in lines[0] and "(Gold)" in lines[0]


class TestInksCommand:
    def test_lists_library_inks_and_sources(self, tmp_path):
        f = tmp_path / "mine.toml"
        f.write_text('[Mint]\nlab_d50 = [80.0, -30.0, 5.0]\n')
        code, out, _ = run("inks", "--inks", str(f))
        assert code == 0
        rows = {l.split()[0]: l for l in out.splitlines()[1:]}
        assert "library" in rows["Gold"] and "--inks" in rows["Mint"] and str(f) in rows["Mint"]

    def test_for_a_job_each_separation_and_how_it_resolved(self, pantone_pdf):
        code, out, err = run("inks", str(pantone_pdf))
        assert code == 0, err
        assert re.search(r"PANTONE 485 C\s+spot\s+file alternate", out)
        assert re.search(r"PANTONE 872 C\s+metallic\s+file alternate\s+.*proofed as metal", out)
        assert re.search(r"Cyan\s+process\s+library", out)


def test_preflight_ink_table_says_where_each_ink_came_from(pantone_pdf, tmp_path):
    report = tmp_path / "r.json"
    code, _, err = run("preflight", str(pantone_pdf), "--format", "json", "-o", str(report), "--dpi", "36")
    assert code in (0, 1, 3), err
    doc = json.loads(report.read_text())
    src = {i["name"]: i["source"] for i in doc["inks"]}
    assert src["PANTONE 485 C"] == "file alternate" and src["Black"] == "library"
    kinds = {i["name"]: i["kind"] for i in doc["inks"]}
    assert kinds["PANTONE 872 C"] == "metallic"
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((Path(__file__).resolve().parent.parent / "schemas" / "preflight-report.schema.json").read_text())
    jsonschema.validate(doc, schema)


def test_batch_csv_has_the_ink_sources(pantone_pdf, tmp_path):
    out = tmp_path / "proofs"
    code, _, err = run("batch", str(pantone_pdf), "-o", str(out), "--env", "studio", "--eye", "0,0,500",
                       "--dpi", "36", "--jobs", "1")
    assert code == 0, err
    rows = list(csv.DictReader((out / "batch.csv").open()))
    sources = dict(s.split("=", 1) for s in rows[0]["ink_sources"].split(";"))
    assert sources["PANTONE 872 C"] == "file alternate" and sources["Cyan"] == "library"


def test_inks_doc_example_loads_with_every_key(tmp_path):
    """docs/inks.md's example is a real ink file: every key it documents loads, with its value."""
    doc = (Path(__file__).resolve().parent.parent / "docs" / "inks.md").read_text()
    example = re.search(r"```toml\n(.*?)```", doc, re.S)[1]
    f = tmp_path / "example.toml"
    f.write_text(example)
    lib = InkLibrary.load([f])
    keys = set(re.findall(r"^\| `(\w+)` \|", doc, re.M))
    import tomllib
    tables = tomllib.loads(example)
    used = {k for t in tables.values() for k in t}
    assert keys - {"cxf", "cxf_name", "cxf_m_condition", "reflectance"} <= used  # CxF needs a file; reflectance below
    for name, table in tables.items():
        ink = lib.find(name)
        assert ink.source == "--inks" and ink.kind == table.get("kind", "spot")
        if "lab_d50" in table:
            assert ink.lab_d50 == tuple(table["lab_d50"])


@pytest.fixture(scope="module")
def shading_pdf(tmp_path_factory) -> Path:
    """A gradient in Gold drawn by a function-based (type 1) shading, the case MuPDF paints in CMYK."""
    b = PdfBuilder()
    fn = b.stream(b"{ pop }", "/FunctionType 4 /Domain [0 1 0 1] /Range [0 1]")
    b.page("q /Sh1 sh Q\n", media=(0, 0, 120, 120),
           resources=f"/Shading << /Sh1 << /ShadingType 1 /ColorSpace {separation('Gold')} /Domain [0 1 0 1] "
                     f"/Matrix [100 0 0 100 10 10] /Function {fn} 0 R >> >>")
    return b.write(tmp_path_factory.mktemp("shade") / "shading.pdf")


@needs_gs
class TestEngineFallback:
    def test_function_shading_spot_keeps_its_plate(self, shading_pdf):
        job = read_pdf(shading_pdf, dpi=36, box="media")[0]
        gold = job.coverage("Gold")
        assert gold is not None and 0.2 < float(gold.mean()) < 0.5  # the ramp 0 → 1 over 100 of 120 pt
        assert any("drawn by Ghostscript instead of MuPDF" in n and "'Gold'" in n and "type 1 shading" in n
                   for n in job.notes)
        assert float(job.cmyk().max()) == 0.0  # not painted in CMYK

    def test_banded_reader_falls_back_too(self, shading_pdf):
        from inkproof.io.pdf import open_pdf_page
        with open_pdf_page(shading_pdf, dpi=36, box="media") as bands:
            assert "Gold" in bands.names and bands.scratch is not None  # Ghostscript's plates
            assert any("drawn by Ghostscript" in n for n in bands.notes)

    def test_many_colorants_fall_back(self, tmp_path):
        b = PdfBuilder()
        names = [f"Spot{i}" for i in range(33)]
        fn = b.stream(b"{ " + b"pop " * 33 + b"0 0 0 0.5 }",
                      f"/FunctionType 4 /Domain [{' '.join(['0 1'] * 33)}] /Range [0 1 0 1 0 1 0 1]")
        dn = f"[/DeviceN [{' '.join('/' + n for n in names)}] /DeviceCMYK {fn} 0 R]"
        b.page(f"q /DN cs {' '.join(['1'] * 33)} scn 10 10 50 50 re f Q", colorspaces={"DN": dn}, media=(0, 0, 80, 80))
        job = read_pdf(b.write(tmp_path / "many.pdf"), dpi=18, box="media")[0]
        assert any("drawn by Ghostscript" in n and "33 colorants" in n for n in job.notes)
        assert sum(1 for s in job.spots if s.coverage.max() > 0) == 33


def test_third_party_devicen_with_lab_alternates_proofs_and_preflights_without_an_ink_file(tmp_path):
    """The veraPDF file of the issue (Red, Green, Blue, each with a Lab alternate; tests/data/pdf)
    was refused ("separation 'Red' has no ink definition"); its alternates now define the inks."""
    vera = Path(__file__).resolve().parent / "data" / "pdf" / "pdfa-spots-rgb-fogra39-intent.pdf"
    job = read_pdf(vera, dpi=18)[0]
    static = render.prepare(job, render.RenderSettings(press="intent"))
    assert {n: static.provenance["inks"][n]["source"] for n in ("Red", "Green", "Blue")} == \
        dict.fromkeys(("Red", "Green", "Blue"), "file alternate")
    report = tmp_path / "r.json"
    run("preflight", str(vera), "--format", "json", "-o", str(report), "--dpi", "36")
    doc = json.loads(report.read_text())
    assert not [f for f in doc["findings"] if f["id"] == "unknown-spot"]
    assert {i["name"]: i["source"] for i in doc["inks"]}["Green"] == "file alternate"
