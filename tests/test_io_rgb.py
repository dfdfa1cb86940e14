"""RGB jobs (PNG, JPEG, RGB TIFF) are converted to the press through their embedded profile (sRGB when
none, noted), as a RIP does; RGB content in a PDF is flagged by preflight with where it is."""

from __future__ import annotations

import io
import json
import warnings

import numpy as np
import pymupdf
import pytest
import tifffile
from PIL import Image

from inkproof.cli import main
from inkproof.color import icc
from inkproof.io import read_job
from inkproof.io.pdf import rgb_content
from inkproof.job import PROCESS_INKS
from inkproof.resources import profiles_dir

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour

D50 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D50"]
#: In-gamut sRGB colours (FOGRA39 holds them all: L* 55–88, chroma ≤ 51).
SAMPLES = np.array([[0.8, 0.5, 0.4], [0.5, 0.6, 0.7], [0.7, 0.7, 0.3], [0.6, 0.6, 0.6], [0.9, 0.85, 0.8],
                    [0.4, 0.55, 0.45]], np.float32)
#: ΔE00 between the press's relative-colorimetric Lab of the converted CMYK and the colour's own
#: sRGB → Lab D50 (IEC 61966-2-1, Bradford): LittleCMS at 8 bits per channel, black-point
#: compensation lifting mid-tones a little, FOGRA39's table interpolation. Measured ≤ 1.2.
ROUND_TRIP_DE00 = 2.0


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    return main(list(argv), stdout=out, stderr=err), out.getvalue(), err.getvalue()


def srgb_lab_d50(rgb):
    xyz = colour.RGB_to_XYZ(np.asarray(rgb, float), colour.RGB_COLOURSPACES["sRGB"], apply_cctf_decoding=True,
                            chromatic_adaptation_transform="Bradford", illuminant=D50)
    return colour.XYZ_to_Lab(xyz, D50)


def swatch_png(path, rgb, *, icc_profile=None, dpi=(150, 150)):
    codes = np.rint(np.asarray(rgb) * 255).astype(np.uint8)[None]
    Image.fromarray(codes, "RGB").save(path, icc_profile=icc_profile, dpi=dpi)
    return path


class TestToThePress:
    def test_untagged_png_is_srgb_converted_to_press_cmyk_colorimetrically(self, tmp_path):
        job = read_job(swatch_png(tmp_path / "s.png", SAMPLES))
        assert job.names == PROCESS_INKS and job.icc_profile is None and job.dpi == (150.0, 150.0)
        assert "RGB job: converted to the press (FOGRA39) from sRGB (no embedded profile: assumed)" in job.notes[0]
        lab = icc.cmyk_to_lab(job.cmyk()[0], "FOGRA39", intent="relative")
        de = colour.delta_E(lab, srgb_lab_d50(np.rint(SAMPLES * 255) / 255), method="CIE 2000")
        assert de.max() <= ROUND_TRIP_DE00

    def test_embedded_profile_is_honoured(self, tmp_path):
        """The same colour stored as Display P3 codes (with the P3 profile) proofs as its sRGB codes do."""
        p3 = colour.RGB_to_RGB(SAMPLES.astype(float), colour.RGB_COLOURSPACES["sRGB"],
                               colour.RGB_COLOURSPACES["Display P3"], apply_cctf_decoding=True,
                               apply_cctf_encoding=True, chromatic_adaptation_transform="Bradford")
        profile = (profiles_dir() / "display" / "DisplayP3-v4.icc").read_bytes()
        tagged = read_job(swatch_png(tmp_path / "p3.png", p3, icc_profile=profile))
        untagged = read_job(swatch_png(tmp_path / "p3-untagged.png", p3))
        assert "from its embedded profile" in tagged.notes[0]
        lab = icc.cmyk_to_lab(tagged.cmyk()[0], "FOGRA39", intent="relative")
        wrong = icc.cmyk_to_lab(untagged.cmyk()[0], "FOGRA39", intent="relative")
        reference = srgb_lab_d50(SAMPLES)
        assert colour.delta_E(lab, reference, method="CIE 2000").max() <= ROUND_TRIP_DE00
        assert colour.delta_E(wrong, reference, method="CIE 2000").max() > ROUND_TRIP_DE00  # P3 taken as sRGB: 3.3

    def test_press_option_chooses_the_press_converted_to(self, tmp_path):
        path = swatch_png(tmp_path / "s.png", SAMPLES)
        f39, f29 = read_job(path), read_job(path, press="FOGRA29")
        assert "(FOGRA29)" in f29.notes[0] and not np.allclose(f39.cmyk(), f29.cmyk(), atol=0.02)

    @pytest.mark.parametrize("kind", ["jpeg", "tiff"])
    def test_jpeg_and_rgb_tiff_are_read_too(self, tmp_path, kind):
        codes = np.full((6, 8, 3), (200, 120, 90), np.uint8)
        if kind == "jpeg":
            path = tmp_path / "photo.jpg"
            Image.fromarray(codes).save(path, quality=95)
        else:
            path = tmp_path / "photo.tif"
            tifffile.imwrite(path, codes, photometric="rgb", resolution=(300, 300), resolutionunit="INCH")
        job = read_job(path)
        assert job.names == PROCESS_INKS and job.notes[0].startswith("RGB job: converted")
        assert 0.05 < float(job.coverage("Magenta").mean()) < 0.9

    def test_proof_records_the_conversion_in_its_settings(self, tmp_path):
        from inkproof.output import read_settings

        job = swatch_png(tmp_path / "s.png", SAMPLES)
        code, out, err = run("proof", str(job), "-o", str(tmp_path / "p.png"), "--env", "studio", "--cube-size", "16")
        assert code == 0, err
        settings = read_settings(tmp_path / "p.png")
        assert settings["rgb_input"].startswith("RGB job: converted to the press (FOGRA39)")


def rgb_pdf(path):
    """Page 1 CMYK only, page 2 a DeviceRGB fill, page 3 an sRGB image (ICCBased N 3) beside a CMYK
    JPEG, page 4 a fill in an ICCBased N 3 colour space selected with cs (MuPDF writes pages 1–3)."""
    doc = pymupdf.open()
    doc.new_page(width=200, height=100).draw_rect(pymupdf.Rect(10, 10, 50, 50), color=None, fill=(0, 0, 0, 1))
    doc.new_page(width=200, height=100).draw_rect(pymupdf.Rect(10, 10, 50, 50), color=None, fill=(1, 0, 0))
    page = doc.new_page(width=200, height=100)
    buf = io.BytesIO()
    Image.fromarray(np.full((8, 16, 3), 200, np.uint8)).save(buf, "PNG")
    page.insert_image(pymupdf.Rect(20, 30, 100, 70), stream=buf.getvalue())
    buf = io.BytesIO()
    Image.fromarray(np.full((8, 16, 4), 200, np.uint8), "CMYK").save(buf, "JPEG")
    page.insert_image(pymupdf.Rect(120, 30, 180, 70), stream=buf.getvalue())
    page = doc.new_page(width=200, height=100)
    profile = (profiles_dir() / "display" / "sRGB-v4.icc").read_bytes()
    icc_xref = doc.get_new_xref()
    doc.update_object(icc_xref, "<< /N 3 >>")
    doc.update_stream(icc_xref, profile)
    page.insert_text((10, 50), " ")  # gives the page a content stream (replaced below)
    doc.xref_set_key(page.xref, "Resources", f"<< /ColorSpace << /CS0 [/ICCBased {icc_xref} 0 R] >> >>")
    doc.update_stream(page.get_contents()[0], b"/CS0 cs 0.2 0.4 0.6 sc 10 10 40 40 re f")
    doc.save(path)
    return path


class TestPdfPreflight:
    def test_rgb_content_is_found_with_where(self, tmp_path):
        pdf = rgb_pdf(tmp_path / "mixed.pdf")
        assert rgb_content(pdf, 1) == []
        (fill,) = rgb_content(pdf, 2)
        assert fill.what == "DeviceRGB colour (1 rg/RG operator) in the page content" and fill.bbox_mm is None
        (image,) = rgb_content(pdf, 3)  # the CMYK JPEG beside it is not RGB
        assert image.what.startswith("image 16×8 px in ICCBased(RGB")
        np.testing.assert_allclose(image.bbox_mm, np.array([20, 30, 100, 70]) * 25.4 / 72, atol=0.01)
        (space,) = rgb_content(pdf, 4)
        assert space.what == "ICCBased RGB colour space /CS0 used in the page content"

    def test_named_spots_called_red_green_blue_are_not_rgb(self, data_dir):
        assert rgb_content(data_dir / "pdf" / "pdfa-spots-rgb-fogra39-intent.pdf", 1) == []

    def test_preflight_flags_rgb_in_a_print_job_per_page_and_validates(self, tmp_path):
        import jsonschema
        from inkproof.preflight import schema_path

        pdf = rgb_pdf(tmp_path / "mixed.pdf")
        code, out, err = run("preflight", str(pdf), "--format", "json")
        report = json.loads(out)
        jsonschema.validate(report, json.loads(schema_path().read_text()))
        rgb = [(f["page"], f["severity"], f["bbox_mm"] is not None) for f in report["findings"]
               if f["id"] == "rgb-content"]
        assert rgb == [(2, "warning", False), (3, "warning", True), (4, "warning", False)]
        assert all("RGB in a print job" in f["message"] for f in report["findings"] if f["id"] == "rgb-content")

    def test_preflight_flags_an_rgb_image_job(self, tmp_path):
        code, out, err = run("preflight", str(swatch_png(tmp_path / "s.png", SAMPLES)), "--format", "json")
        (finding,) = [f for f in json.loads(out)["findings"] if f["id"] == "rgb-content"]
        assert "the whole image is RGB" in finding["message"]


class TestStraightToTheDisplay:
    def test_rgb_display_shows_the_file_as_a_colour_managed_viewer_does(self, tmp_path):
        """sRGB codes on an sRGB display come back as they are (LittleCMS, 8 bits: within a code);
        the press path would not (paper white and the press gamut change them)."""
        from inkproof.output import read_settings

        job = swatch_png(tmp_path / "s.png", SAMPLES)
        out = tmp_path / "display.png"
        code, text, err = run("proof", str(job), "--rgb", "display", "-o", str(out))
        assert code == 0, err
        shown = np.asarray(Image.open(out), np.int16)[0]
        assert np.abs(shown - np.rint(SAMPLES * 255)).max() <= 1
        settings = read_settings(out)
        assert settings["rgb_input"].startswith("RGB job: shown straight on the display (sRGB) from sRGB")
        code, text, err = run("proof", str(job), "--env", "studio", "--cube-size", "16", "-o", str(tmp_path / "p.png"))
        printed = np.asarray(Image.open(tmp_path / "p.png"), np.int16)[0]
        assert np.abs(printed - np.rint(SAMPLES * 255)).max() > 3

    def test_rgb_display_leaves_cmyk_jobs_to_the_press(self, tmp_path, examples_dir):
        code, text, err = run("proof", str(examples_dir / "card.tif"), "--rgb", "display", "--env", "studio",
                              "--cube-size", "16", "-o", str(tmp_path / "card.png"))
        assert code == 0 and "inks Cyan, Magenta, Yellow, Black, Gold" in text, err


def test_photoshop_rgb_tiff_with_alpha_and_a_mask_is_an_rgb_job(data_dir):
    """TwelveMonkeys' Photoshop CC 2018 RGB TIFF (RGB + transparency + a mask channel)."""
    job = read_job(data_dir / "rgb-photoshop-channel-names.tif")
    assert job.names == PROCESS_INKS and job.shape == (100, 100)
    assert job.notes[0].startswith("RGB job: converted to the press (FOGRA39)")
    assert "2 channels after R, G, B (alpha, masks) dropped" in job.notes[1]
