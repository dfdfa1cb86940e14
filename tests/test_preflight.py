"""Preflight: every check on a job built to trigger it and on one built not to; rules, reports, exit codes.

Jobs are built in memory (``make_job``) at 600 dpi, so each test states exactly what it prints;
PDFs for the end-to-end tests are written by ``write_pdf`` (a few lines of PDF syntax).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from inkproof.color import icc
from inkproof.errors import InputError
from inkproof.inks import InkLibrary
from inkproof.job import Job, Separation
from inkproof.preflight import preflight_file, run_preflight, schema_path
from inkproof.preflight.checks import check_page, plate_key, thin_mask
from inkproof.preflight.rules import builtin_rules, load_rules

DATA = Path(__file__).parent / "data" / "preflight"
DPI = 600.0
PX_PER_MM = DPI / 25.4
SIZE_MM = 40.0


def mm(v: float) -> int:
    return int(round(v * PX_PER_MM))


def plane() -> np.ndarray:
    n = mm(SIZE_MM)
    return np.zeros((n, n), np.float32)


def rect(p: np.ndarray, x0, y0, x1, y1, value=1.0) -> np.ndarray:
    p = p.copy()
    p[mm(y0):mm(y1), mm(x0):mm(x1)] = value
    return p


def make_job(spots: dict | None = None, process: dict | None = None, *, spots_first=True, dpi=DPI,
             icc_profile=None, source="job.tif") -> Job:
    """CMYK (absent = empty) plus spot planes; spots printed before the process inks by default
    (metal down first, as a press runs it)."""
    proc = [Separation(n, (process or {}).get(n, plane())) for n in ("Cyan", "Magenta", "Yellow", "Black")]
    sp = [Separation(n, c) for n, c in (spots or {}).items()]
    seps = sp + proc if spots_first else proc + sp
    return Job(tuple(seps), (dpi, dpi), Path(source), icc_profile, None)


@pytest.fixture(scope="module")
def library():
    return InkLibrary.load()


@pytest.fixture(scope="module")
def rules():
    return load_rules("sheetfed-coated")


def run(job, rules, library, **kw):
    kw.setdefault("press", "FOGRA39")
    return check_page(job, rules=rules, library=library, **kw).findings


def problems(findings, check=None):
    return [f for f in findings if f.severity != "info" and (check is None or f.id == check)]


def clean_job() -> Job:
    """A gold panel on bare paper, cyan beside it: nothing to report."""
    return make_job({"Gold": rect(plane(), 5, 5, 20, 20)}, {"Cyan": rect(plane(), 25, 5, 35, 35, 0.5)})


class TestCleanJob:
    def test_no_problem_on_a_clean_job(self, rules, library):
        assert problems(run(clean_job(), rules, library)) == []

    @pytest.mark.parametrize("name", builtin_rules())
    def test_no_problem_under_any_builtin_rules(self, library, name):
        assert problems(run(clean_job(), load_rules(name), library)) == []

    def test_separations_listed_with_coverage(self, rules, library):
        seps = {f.inks[0]: f for f in run(clean_job(), rules, library) if f.id == "separations"}
        assert set(seps) == {"Gold", "Cyan", "Magenta", "Yellow", "Black"}
        assert seps["Gold"].value == pytest.approx(100 * 15 * 15 / 40 ** 2, rel=0.02)
        assert seps["Gold"].bbox_mm == pytest.approx([5, 5, 20, 20], abs=0.05)
        assert seps["Gold"].area_mm2 == pytest.approx(225, rel=0.02)


class TestSpotNames:
    def test_unknown_spot(self, rules, library):
        found = problems(run(make_job({"Mystery Foil": rect(plane(), 1, 1, 5, 5)}), rules, library), "unknown-spot")
        assert [f.inks for f in found] == [["Mystery Foil"]] and found[0].severity == "error"

    def test_known_spots_are_not_unknown(self, rules, library):
        job = make_job({"Gold": rect(plane(), 1, 1, 5, 5), "PANTONE 877 C": rect(plane(), 10, 1, 15, 5)})
        assert problems(run(job, rules, library), "unknown-spot") == []

    @pytest.mark.parametrize("names", [("Gold", "GOLD"), ("Gold", "Gold 2"), ("PANTONE 871 C", "PANTONE 871C"),
                                       ("Gold", "PANTONE 871 C")])
    def test_near_duplicates(self, rules, library, names):
        job = make_job({n: rect(plane(), 1 + 10 * i, 1, 8 + 10 * i, 8) for i, n in enumerate(names)})
        found = problems(run(job, rules, library), "duplicate-spot")
        assert len(found) == 1 and sorted(found[0].inks) == sorted(names)

    def test_different_inks_are_not_duplicates(self, rules, library):
        job = make_job({"Gold": rect(plane(), 1, 1, 8, 8), "Silver": rect(plane(), 11, 1, 18, 8)})
        assert problems(run(job, rules, library), "duplicate-spot") == []

    def test_plate_key_keeps_pantone_numbers(self):
        assert plate_key("PANTONE 871") != plate_key("PANTONE 872")


class TestTac:
    def test_over_the_limit(self, rules, library):
        full = rect(plane(), 10, 10, 20, 20, 0.9)
        found = problems(run(make_job(process={n: full for n in ("Cyan", "Magenta", "Yellow", "Black")}),
                             rules, library), "tac")
        assert len(found) == 1
        f = found[0]
        assert f.value == pytest.approx(360, abs=0.1) and f.area_mm2 == pytest.approx(100, rel=0.03)
        assert f.bbox_mm == pytest.approx([10, 10, 20, 20], abs=0.05)

    def test_spots_count_in_tac(self, rules, library):
        p = rect(plane(), 10, 10, 20, 20, 0.65)  # CMYK 260 % passes alone; with solid gold 360 %
        process = {n: p for n in ("Cyan", "Magenta", "Yellow", "Black")}
        assert problems(run(make_job(process=process), rules, library), "tac") == []
        found = problems(run(make_job({"Gold": rect(plane(), 10, 10, 20, 20)}, process), rules, library), "tac")
        assert len(found) == 1 and found[0].value == pytest.approx(360, abs=0.5)

    def test_under_the_limit_and_tiny_excess(self, rules, library):
        p = rect(plane(), 10, 10, 20, 20, 0.8)  # 4 × 80 = 320 % < 330 %
        tiny = rect(plane(), 30, 30, 30.5, 30.5, 1.0)  # 400 % on 0.25 mm² < tac-min-area-mm2
        process = {n: np.maximum(p, tiny) for n in ("Cyan", "Magenta", "Yellow", "Black")}
        assert problems(run(make_job(process=process), rules, library), "tac") == []


def _line(width_mm: float, *, angle_deg: float = 0.0, length_mm: float = 25.0) -> np.ndarray:
    """A straight line of ``width_mm`` through the page centre."""
    n = mm(SIZE_MM)
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / PX_PER_MM - SIZE_MM / 2
    a = np.radians(angle_deg)
    across = np.abs(-np.sin(a) * x + np.cos(a) * y)
    along = np.abs(np.cos(a) * x + np.sin(a) * y)
    return ((across <= width_mm / 2) & (along <= length_mm / 2)).astype(np.float32)


class TestMetallicGeometry:
    @pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 90.0])
    def test_thin_line_found(self, rules, library, angle):
        found = problems(run(make_job({"Gold": _line(0.06, angle_deg=angle)}), rules, library), "metallic-thin")
        assert len(found) == 1 and found[0].inks == ["Gold"]
        assert found[0].area_mm2 == pytest.approx(25 * 0.06, rel=0.5)

    @pytest.mark.parametrize("angle", [0.0, 30.0, 45.0])
    def test_wide_line_and_shapes_not_flagged(self, rules, library, angle):
        n = mm(SIZE_MM)
        y, x = np.mgrid[0:n, 0:n] / PX_PER_MM
        disc = (((x - 8) ** 2 + (y - 8) ** 2) <= 4 ** 2).astype(np.float32)
        gold = np.maximum(_line(0.4, angle_deg=angle), np.maximum(disc, rect(plane(), 28, 28, 38, 38)))
        assert problems(run(make_job({"Gold": gold}), rules, library), "metallic-thin") == []

    def test_thin_line_attached_to_a_panel(self):
        mask = np.zeros((200, 200), bool)
        mask[50:150, 20:100] = True      # a wide panel…
        mask[99:101, 100:190] = True     # …with a 2 px hairline leaving it
        thin = thin_mask(mask, 6.0)
        assert thin[99:101, 120:190].all() and not thin[60:140, 30:90].any()

    def test_speck_found_and_big_areas_not(self, rules, library):
        gold = rect(rect(plane(), 5, 5, 20, 20), 30, 30, 30.6, 30.6)  # 0.36 mm² dot
        found = problems(run(make_job({"Gold": gold}), rules, library), "metallic-speck")
        assert len(found) == 1 and found[0].area_mm2 == pytest.approx(0.36, rel=0.15)
        assert found[0].bbox_mm == pytest.approx([30, 30, 30.6, 30.6], abs=0.05)
        assert problems(run(clean_job(), rules, library), "metallic-speck") == []

    def test_metallic_fraction(self, rules, library):
        big = make_job({"Gold": rect(plane(), 0, 0, 40, 35)})  # 87.5 % of the page
        f = [f for f in run(big, rules, library) if f.id == "metallic-fraction"]
        assert f[0].severity == "warning" and f[0].value == pytest.approx(87.5, abs=0.5)
        f = [f for f in run(clean_job(), rules, library) if f.id == "metallic-fraction"]
        assert f[0].severity == "info" and f[0].value == pytest.approx(14.06, abs=0.3)

    def test_no_metallic_checks_without_metallic_ink(self, rules, library):
        ids = {f.id for f in run(make_job(process={"Black": rect(plane(), 1, 1, 2, 2)}), rules, library)}
        assert not ids & {"metallic-thin", "metallic-speck", "metallic-fraction"}


def _with_policy(policy: str):
    r = load_rules("sheetfed-coated")
    return type(r)(r.name, r.description, r.press, {**r.thresholds, "overprint-policy": policy}, r.sources,
                   r.severity, r.files)


class TestStacking:
    def job(self, tint: float, *, spots_first: bool):
        gold = rect(plane(), 5, 5, 20, 20)
        return make_job({"Gold": gold}, {"Black": rect(plane(), 10, 10, 15, 15, tint)}, spots_first=spots_first)

    @pytest.mark.parametrize("spots_first", [True, False])
    def test_forbid(self, library, spots_first):
        found = problems(run(self.job(0.2, spots_first=spots_first), _with_policy("forbid"), library),
                         "metallic-overprint")
        assert len(found) == 1 and found[0].inks == ["Gold", "Black"]
        assert found[0].area_mm2 == pytest.approx(25, rel=0.05)

    def test_require_knockout(self, library):
        r = _with_policy("require-knockout")
        under = problems(run(self.job(0.2, spots_first=False), r, library), "metallic-overprint")
        assert len(under) == 1 and "under" in under[0].message
        assert problems(run(self.job(0.2, spots_first=True), r, library)) == []  # tint over metal: fine

    def test_allow(self, library):
        r = _with_policy("allow")
        assert problems(run(self.job(0.2, spots_first=False), r, library)) == []
        assert problems(run(self.job(0.2, spots_first=True), r, library)) == []

    @pytest.mark.parametrize("policy", ["allow", "require-knockout"])
    def test_heavy_tint_over_metal(self, library, policy):
        found = problems(run(self.job(0.6, spots_first=True), _with_policy(policy), library), "metallic-tint")
        assert len(found) == 1 and found[0].value == pytest.approx(60, abs=0.5)

    def test_knocked_out_job_is_clean_under_forbid(self, library):
        job = make_job({"Gold": rect(plane(), 5, 5, 20, 20)}, {"Black": rect(plane(), 22, 5, 30, 20)})
        assert problems(run(job, _with_policy("forbid"), library)) == []


class TestJobLevel:
    def test_low_resolution(self, rules, library):
        n = 100
        job = Job((Separation("Black", np.zeros((n, n), np.float32)),), (150.0, 150.0), Path("j.tif"))
        found = problems(run(job, rules, library), "resolution")
        assert found and found[0].value == 150
        assert problems(run(clean_job(), rules, library), "resolution") == []

    def test_missing_output_intent(self, rules, library):
        found = problems(run(clean_job(), rules, library, is_pdf=True), "output-intent")
        assert len(found) == 1
        with_intent = make_job({"Gold": rect(plane(), 5, 5, 20, 20)},
                               icc_profile=icc.press_profile("FOGRA39").data, source="j.pdf")
        assert problems(run(with_intent, rules, library, is_pdf=True)) == []

    def test_embedded_profile_differs_from_press(self, rules, library):
        job = make_job({"Gold": rect(plane(), 5, 5, 20, 20)}, icc_profile=icc.press_profile("FOGRA29").data)
        found = problems(run(job, rules, library, press="FOGRA39"), "profile-mismatch")
        assert len(found) == 1
        assert problems(run(job, rules, library, press="FOGRA29"), "profile-mismatch") == []
        assert problems(run(job, rules, library, press="embedded"), "profile-mismatch") == []

    def test_spot_outside_display_gamut(self, rules):
        library = InkLibrary.load([DATA / "neon-ink.toml"])
        job = make_job({"Neon Green": rect(plane(), 5, 5, 10, 10)})
        found = problems(run(job, rules, library), "display-gamut")
        assert len(found) == 1 and found[0].value > rules["gamut-delta-e-max"]
        assert found[0].bbox_mm == pytest.approx([5, 5, 10, 10], abs=0.05)
        assert [f for f in run(clean_job(), rules, library) if f.id == "display-gamut"] == []


class TestRules:
    def test_builtins(self):
        assert set(builtin_rules()) >= {"sheetfed-coated", "sheetfed-uncoated", "web-coated", "digital"}
        for name in builtin_rules():
            r = load_rules(name)
            assert all(r.sources.get(k) for k in r.thresholds), name  # every threshold names its source

    def test_user_file_extends_and_overrides(self):
        r = load_rules(DATA / "strict.toml")
        base = load_rules("sheetfed-coated")
        assert r["tac-limit-percent"] == 280 and r["overprint-policy"] == "forbid"
        assert r["metallic-min-line-mm"] == base["metallic-min-line-mm"]
        assert r.sources["tac-limit-percent"] == "test: our press" and r.severity["metallic-speck"] == "info"

    @pytest.mark.parametrize("text, words", [
        ('extends = "sheetfed-coated"\n[thresholds]\ntac-limt-percent = 3', "unknown threshold"),
        ('extends = "sheetfed-coated"\n[thresholds]\noverprint-policy = "sometimes"', "overprint-policy"),
        ('extends = "loop.toml"', "loop"),
        ('[thresholds]\ntac-limit-percent = 300', "lacks threshold"),
        ('extends = "sheetfed-coated"\n[severity]\ntac = "fatal"', "severity"),
    ])
    def test_bad_rule_files(self, tmp_path, text, words):
        f = tmp_path / "loop.toml"
        f.write_text(text)
        with pytest.raises(InputError, match=words):
            load_rules(f)

    def test_unknown_rule_set(self):
        with pytest.raises(InputError, match="unknown rule set"):
            load_rules("offset-on-the-moon")


def _pdf_with_images(path, images):
    """A PDF page (A5) with RGB images placed at given sizes: [(px, rect_pt), …]."""
    import pymupdf
    doc = pymupdf.open()
    page = doc.new_page(width=420, height=595)
    for px, rect in images:
        pix = pymupdf.Pixmap(pymupdf.csRGB, pymupdf.IRect(0, 0, px, px), False)
        pix.clear_with(180)
        page.insert_image(pymupdf.Rect(*rect), pixmap=pix)
    doc.save(str(path))
    return path


def test_placed_image_below_the_minimum_effective_resolution_is_found(tmp_path):
    # 60 px over 2 inches = 30 dpi (found); 900 px over 1 inch = 900 dpi (fine)
    pdf = _pdf_with_images(tmp_path / "lowres.pdf", [(60, (72, 72, 216, 216)), (900, (250, 400, 322, 472))])
    result = preflight_file(pdf, dpi=72)
    low = [f for p in result.pages for f in p.findings if f.id == "resolution" and f.severity != "info"]
    assert len(low) == 1
    assert low[0].value == pytest.approx(30.0, rel=0.01)
    x0, y0, x1, y1 = low[0].bbox_mm
    assert (x0, y0) == pytest.approx((25.4, 25.4), abs=0.5) and x1 - x0 == pytest.approx(50.8, abs=0.5)


def test_sharp_placed_images_give_no_resolution_finding(tmp_path):
    pdf = _pdf_with_images(tmp_path / "sharp.pdf", [(900, (72, 72, 144, 144))])
    result = preflight_file(pdf, dpi=72)
    assert not [f for p in result.pages for f in p.findings if f.id == "resolution" and f.severity != "info"]


def _samples_page() -> "PdfPageSamples":
    """A PDF page's 8-bit plates with something for every check: solid Gold with a hairline and
    specks, Gold under heavy process ink (TAC over the limit, tint over metal, overprint), a
    duplicate and an unknown spot, and a field of every sample value 0…255 (each threshold's edge)."""
    from inkproof.io.pdf import PdfPageSamples

    rng = np.random.default_rng(15)
    n = mm(SIZE_MM)
    levels = rng.integers(0, 256, (mm(8), n), dtype=np.uint8)  # rows 30–38 mm: every value, at random
    planes = {name: np.zeros((n, n), np.uint8) for name in ("Gold", "Gold 2", "Cyan", "Magenta", "Yellow",
                                                            "Black", "PANTONE 999 X")}
    planes["Gold"][mm(5):mm(20), mm(5):mm(20)] = 255
    planes["Gold"][mm(22):mm(22) + 1, mm(5):mm(35)] = 255  # a one-pixel hairline
    planes["Gold"][mm(25):mm(25) + 2, mm(5):mm(35):40] = 200  # 2 × 2 px specks
    planes["Gold 2"][mm(26):mm(28), mm(30):mm(35)] = 255
    planes["PANTONE 999 X"][mm(1):mm(3), mm(30):mm(38)] = 128
    for i, name in enumerate(("Cyan", "Magenta", "Yellow", "Black")):
        planes[name][mm(10):mm(18), mm(10):mm(18)] = 230 - 20 * i
        planes[name][mm(30):mm(38)] = np.roll(levels, 37 * i, axis=1)
    planes["Gold"][mm(30):mm(38)] = levels
    names = ("Gold", "Cyan", "Magenta", "Yellow", "Black", "Gold 2", "PANTONE 999 X")  # metal down first
    return PdfPageSamples(names, tuple(planes[k] for k in names), (DPI, DPI), Path("in-memory.pdf"))


@pytest.mark.parametrize("policy", ["allow", "forbid"])
def test_checks_on_a_pdf_pages_8_bit_samples_find_what_they_find_on_its_float_job(policy, library):
    # preflight checks PDF pages as read_pdf_samples gives them (uint8, a quarter of the memory);
    # every finding, mask, ink statistic and the TAC map must be those of the float32 Job read_pdf
    # gives. Tolerance: mean coverage is summed exactly from the samples' histogram, float32 on the
    # Job: equal to 1e-4 % (it is rounded to 1e-3 % in the report).
    samples = _samples_page()
    rules = _with_policy(policy)
    a = check_page(samples, rules=rules, library=library, press="FOGRA39", is_pdf=True)
    b = check_page(samples.job(), rules=rules, library=library, press="FOGRA39", is_pdf=True)
    ids = {f.id for f in a.findings if f.severity != "info"}
    assert {"tac", "metallic-thin", "metallic-speck", "unknown-spot", "duplicate-spot"} <= ids
    assert ("metallic-overprint" if policy == "forbid" else "metallic-tint") in ids
    assert len(a.findings) == len(b.findings)
    for fa, fb in zip(a.findings, b.findings):
        ja, jb = fa.to_json(), fb.to_json()
        if fa.id == "separations":
            assert ja.pop("value") == pytest.approx(jb.pop("value"), abs=1e-4)
            assert ja.pop("message") == jb.pop("message")
        assert ja == jb
        assert (fa.mask is None) == (fb.mask is None)
        if fa.mask is not None:
            assert np.array_equal(fa.mask, fb.mask), fa.id
    for ia, ib in zip(a.inks, b.inks, strict=True):
        assert ia.pop("coverage_percent") == pytest.approx(ib.pop("coverage_percent"), abs=1e-4)
        assert ia == ib
    assert np.array_equal(a.tac_percent, b.tac_percent)
    assert a.tac_percent.dtype == np.float32 and a.tac_percent.shape == samples.shape


def test_specks_are_counted_past_what_16_bit_labels_hold():
    from inkproof.preflight.checks import speck_mask

    mask = np.zeros((602, 602), bool)
    mask[1::2, 1::2] = True  # 301² = 90 601 single pixels, none touching (8-connected)
    specks, n = speck_mask(mask, 2.0)
    assert n == 301 * 301
    assert np.array_equal(specks, mask)
