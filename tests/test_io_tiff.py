"""TIFF job readers: CMYK + spot channels (Photoshop) and single-plate sets (Ghostscript tiffsep)."""

from pathlib import Path

import numpy as np
import pytest
import tifffile

from inkproof.errors import InputError
from inkproof.io import read_job, read_plates, read_tiff
from inkproof.io.photoshop import ChannelDisplay, ChannelKind, build_image_resources
from inkproof.io.tiff import check_tiff_header
from inkproof.job import PROCESS_INKS, SpotHint

# float32 coverage of an integer sample is exact to within float32 rounding of v / (2^bits − 1)
COVERAGE_TOL = 1e-6
H, W = 24, 36
GOLD_HINT = SpotHint("Lab", (72.0, 6.0, 48.0), 1.0)


def ramp(bits: int, n: int, rng) -> np.ndarray:
    """(n, H, W) integer samples covering the full range, 0 and the maximum included."""
    top = 2 ** bits - 1
    a = rng.integers(0, top + 1, (n, H, W), dtype=np.uint32)
    a[:, 0, 0], a[:, 0, 1] = 0, top
    return a.astype(np.uint8 if bits == 8 else np.uint16)


def write_cmyk(path: Path, planes: np.ndarray, *, names=None, hints=(), extrasamples=None,
               planar=False, **kw) -> Path:
    """A Separated TIFF with ``planes`` (S, H, W), Photoshop resources when ``names`` is given."""
    n_extra = planes.shape[0] - 4
    extratags = list(kw.pop("extratags", []))
    if names is not None:
        block = build_image_resources(names, list(hints))
        extratags.append((34377, "B", len(block), block, True))
    data = planes if planar else np.moveaxis(planes, 0, -1)
    tifffile.imwrite(path, data, photometric="separated", planarconfig="separate" if planar else "contig",
                     extrasamples=extrasamples if extrasamples is not None else ["unspecified"] * n_extra,
                     extratags=extratags, metadata=None, **kw)
    return path


class TestReadTiffRealFiles:
    def test_photoshop_cmyk_with_alpha_reads_as_four_process_plates(self, data_dir):
        job = read_tiff(data_dir / "cmyk-alpha-embedded-swop.tif")
        assert job.names == PROCESS_INKS
        assert job.shape == (248, 285)
        assert job.dpi == (300.0, 300.0)
        assert any("associated alpha" in n and "dropped" in n for n in job.notes)

    def test_embedded_profile_and_its_description_are_recorded(self, data_dir):
        job = read_tiff(data_dir / "cmyk-alpha-embedded-swop.tif")
        assert job.icc_description == "U.S. Web Coated (SWOP) v2"
        assert job.icc_profile is not None and len(job.icc_profile) == 557168
        assert job.icc_profile[36:40] == b"acsp"

    def test_process_coverage_is_value_over_255(self, data_dir):
        path = data_dir / "cmyk-alpha-embedded-swop.tif"
        raw = tifffile.imread(path)
        job = read_tiff(path)
        np.testing.assert_allclose(job.coverage("Black"), raw[..., 3] / 255.0, atol=COVERAGE_TOL)
        assert job.coverage("Black").max() == 1.0  # black text is solid K: not inverted

    def test_rgb_tiff_is_refused_naming_its_photometric(self, data_dir):
        with pytest.raises(InputError, match=r"rgb-photoshop-channel-names\.tif: is RGB, not a CMYK print job"):
            read_tiff(data_dir / "rgb-photoshop-channel-names.tif")


class TestReadTiffLayouts:
    @pytest.mark.parametrize("bits", [8, 16])
    @pytest.mark.parametrize("planar", [False, True])
    @pytest.mark.parametrize("layout", [{}, {"tile": (16, 16)}, {"rowsperstrip": 5}])
    @pytest.mark.parametrize("compression", [None, "lzw", "zlib", "packbits"])
    def test_any_layout_gives_the_same_coverage(self, tmp_path, rng, bits, planar, layout, compression):
        planes = ramp(bits, 5, rng)
        path = write_cmyk(tmp_path / "job.tif", planes, names=["Gold"], hints=[GOLD_HINT], planar=planar,
                          compression=compression, **layout)
        job = read_tiff(path)
        top = 2 ** bits - 1
        assert job.names == PROCESS_INKS + ("Gold",)
        for i in range(4):
            np.testing.assert_allclose(job.separations[i].coverage, planes[i] / top, atol=COVERAGE_TOL)
        np.testing.assert_allclose(job.coverage("Gold"), 1 - planes[4] / top, atol=COVERAGE_TOL)
        assert all(s.coverage.dtype == np.float32 for s in job.separations)

    def test_photoshop_spot_channel_zero_is_solid_ink(self, tmp_path):
        planes = np.zeros((5, H, W), np.uint8)
        planes[4] = 255
        planes[4, :, : W // 2] = 0  # Photoshop: 0 = solid spot ink
        job = read_tiff(write_cmyk(tmp_path / "job.tif", planes, names=["Gold"], hints=[GOLD_HINT]))
        gold = job.coverage("Gold")
        assert gold[:, : W // 2].min() == 1.0 and gold[:, W // 2:].max() == 0.0
        assert job.spots[0].hint == GOLD_HINT

    def test_process_polarity_can_be_asked_for(self, tmp_path):
        planes = np.zeros((5, H, W), np.uint8)
        planes[4, :, : W // 2] = 255
        path = write_cmyk(tmp_path / "job.tif", planes)
        job = read_tiff(path, spot_names=["Gold"], spot_polarity="process")
        assert job.coverage("Gold")[:, : W // 2].min() == 1.0 and job.coverage("Gold")[:, W // 2:].max() == 0.0

    def test_orientation_tag_is_applied(self, tmp_path):
        planes = np.zeros((4, H, W), np.uint8)
        planes[3, 0, 0] = 255
        path = write_cmyk(tmp_path / "job.tif", planes, extratags=[(274, "H", 1, 3, True)])
        black = read_tiff(path).coverage("Black")
        assert black[-1, -1] == 1.0 and black[0, 0] == 0.0  # orientation 3: rotated 180°


class TestReadTiffChannels:
    def test_unassociated_alpha_is_not_an_ink(self, tmp_path, rng):
        planes = ramp(8, 6, rng)
        path = write_cmyk(tmp_path / "job.tif", planes, names=["Gold", "Alpha 1"],
                          extrasamples=["unspecified", "unassalpha"], hints=[GOLD_HINT,
                          ChannelDisplay(ChannelKind.ALPHA, SpotHint("RGB", (1.0, 0.0, 0.0), 0.5))])
        job = read_tiff(path)
        assert job.names == PROCESS_INKS + ("Gold",)
        assert any("unassociated alpha" in n for n in job.notes)

    def test_photoshop_alpha_channel_is_not_an_ink(self, tmp_path, rng):
        mask = ChannelDisplay(ChannelKind.ALPHA_SELECTED, SpotHint("RGB", (1.0, 0.0, 0.0), 0.5))
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 6, rng), names=["Selection", "Silver"],
                          hints=[mask, SpotHint("Lab", (75.0, 0.0, 0.0), 1.0)])
        job = read_tiff(path)
        assert job.names == PROCESS_INKS + ("Silver",)
        assert any("'Selection'" in n and "mask" in n for n in job.notes)

    def test_unnamed_spot_channel_asks_for_spot_names(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 5, rng))
        with pytest.raises(InputError, match=r"job\.tif: .*no name.*--spot-names"):
            read_tiff(path)

    def test_spot_names_name_unnamed_channels_in_order(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 6, rng))
        job = read_tiff(path, spot_names=["Gold", "Silver"])
        assert job.names == PROCESS_INKS + ("Gold", "Silver")
        assert any("Photoshop's polarity" in n for n in job.notes)

    def test_spot_names_count_must_match(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 6, rng))
        with pytest.raises(InputError, match="2 spot channel.*gives 1"):
            read_tiff(path, spot_names=["Gold"])

    def test_names_in_the_file_win_over_spot_names(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 5, rng), names=["Gold"], hints=[GOLD_HINT])
        job = read_tiff(path, spot_names=["Silver"])
        assert job.names[-1] == "Gold"
        assert any("--spot-names ignored" in n for n in job.notes)

    def test_ink_names_tag_names_spot_channels(self, tmp_path, rng):
        inknames = "Cyan\0Magenta\0Yellow\0Black\0PANTONE 871 C\0"
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 5, rng), extratags=[(333, "s", 0, inknames, True)])
        assert read_tiff(path).names[-1] == "PANTONE 871 C"

    def test_spot_named_like_a_process_ink_is_refused(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 5, rng), names=["Black"], hints=[GOLD_HINT])
        with pytest.raises(InputError, match="process ink"):
            read_tiff(path)


class TestReadTiffMetadata:
    def test_centimetre_resolution_is_converted_to_dpi(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng), resolution=(118.11, 47.244),
                          resolutionunit="CENTIMETER")
        assert read_tiff(path).dpi == pytest.approx((300.0, 120.0), rel=1e-4)

    def test_missing_resolution_defaults_to_300_dpi_with_a_note(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng))
        job = read_tiff(path)
        assert job.dpi == (300.0, 300.0)
        assert any("assumed 300 dpi" in n for n in job.notes)

    def test_unreadable_profile_is_a_note_not_a_crash(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng), iccprofile=b"not an ICC profile at all" * 8)
        job = read_tiff(path)
        assert job.icc_profile.startswith(b"not an ICC") and job.icc_description is None
        assert any("ICC profile is unreadable" in n for n in job.notes)


class TestReadTiffErrors:
    def test_missing_file(self, tmp_path):
        with pytest.raises(InputError, match=r"nothere\.tif: no such file"):
            read_job(tmp_path / "nothere.tif")

    def test_not_a_tiff(self, tmp_path):
        path = tmp_path / "job.tif"
        path.write_bytes(b"P6\n4 4\n255\n" + bytes(48))
        with pytest.raises(InputError, match=r"job\.tif: not a TIFF file"):
            read_tiff(path)

    def test_pdf_is_named_as_such(self, tmp_path):
        path = tmp_path / "job.pdf"
        path.write_bytes(b"%PDF-1.7\n%\xe2\xe3\xcf\xd3\n")
        with pytest.raises(InputError, match="is a PDF"):
            read_job(path)

    @pytest.mark.parametrize("keep", [9000, 18500, 19000])
    def test_real_file_cut_short_is_a_truncated_tiff(self, data_dir, tmp_path, keep):
        """Cut before the IFD (9000), inside it (18500) and inside the embedded profile (19000)."""
        path = tmp_path / "cut.tif"
        path.write_bytes((data_dir / "cmyk-alpha-embedded-swop.tif").read_bytes()[:keep])
        with pytest.raises(InputError, match=r"cut\.tif: truncated"):
            read_job(path)

    def test_image_data_cut_short_is_a_truncated_tiff(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng))
        data = path.read_bytes()
        path.write_bytes(data[: len(data) - 100])
        with pytest.raises(InputError, match=r"job\.tif: truncated TIFF: image data runs to byte"):
            read_tiff(path)

    def test_zero_size_image(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng))
        with tifffile.TiffFile(path) as tif:
            tag = tif.pages.first.tags[256]  # ImageWidth, SHORT, stored in the entry itself
            value_at = tag.valueoffset
        data = bytearray(path.read_bytes())
        data[value_at:value_at + 2] = b"\0\0"
        path.write_bytes(bytes(data))
        with pytest.raises(InputError, match=r"job\.tif: .*(zero-size|truncated or damaged)"):
            read_tiff(path)

    @pytest.mark.parametrize("bigtiff", [False, True])
    @pytest.mark.parametrize("layout", [{}, {"tile": (16, 16)}, {"planar": True, "rowsperstrip": 3}])
    def test_header_check_reads_the_layout_tifffile_writes(self, tmp_path, rng, bigtiff, layout):
        """The IFD 0 check (run before tifffile) agrees with tifffile on classic and BigTIFF files,
        stripped, tiled and planar, and the file still reads."""
        planes = ramp(16, 5, rng)
        path = write_cmyk(tmp_path / "job.tif", planes, names=["Gold"], bigtiff=bigtiff, **layout)
        header = check_tiff_header(path)
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            assert (header.width, header.height, header.samples) == (page.imagewidth, page.imagelength, 5)
            assert header.bits == (16,) * 5 and header.planar == (2 if layout.get("planar") else 1)
            assert header.segments == len(page.dataoffsets)
            assert header.tile == ((16, 16) if "tile" in layout else None)
        assert read_tiff(path).names == ("Cyan", "Magenta", "Yellow", "Black", "Gold")

    def test_integer_field_stored_as_text_is_named(self, tmp_path, rng):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng))
        with tifffile.TiffFile(path) as tif:
            at = tif.pages.first.tags[262].offset  # PhotometricInterpretation's entry
        data = bytearray(path.read_bytes())
        data[at + 2:at + 4] = (2).to_bytes(2, "little")  # type ASCII
        path.write_bytes(bytes(data))
        with pytest.raises(InputError, match=r"job\.tif: damaged TIFF header: PhotometricInterpretation "
                                             r"\(262\) is stored as ASCII"):
            read_tiff(path)

    def test_photoshop_resources_stored_as_numbers_are_a_note(self, tmp_path, rng):
        """Tag 34377 retyped BYTE → SHORT (one damaged byte) gave tifffile's tuple of ints to bytes():
        a ValueError traceback. Now the block is ignored with a note and the channels need names."""
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 5, rng), names=["Gold"])
        with tifffile.TiffFile(path) as tif:
            at = tif.pages.first.tags[34377].offset
        data = bytearray(path.read_bytes())
        data[at + 2:at + 4] = (3).to_bytes(2, "little")  # SHORT: twice the bytes, still inside the file
        path.write_bytes(bytes(data))
        job = read_tiff(path, spot_names=["Gold"])
        assert job.names[-1] == "Gold"
        assert any("Photoshop image resources (tag 34377) is stored as SHORT" in n for n in job.notes)

    @pytest.mark.parametrize("resolution", [float("nan"), float("inf"), 1e12])
    def test_damaged_resolution_falls_back_to_300_dpi(self, tmp_path, rng, resolution):
        path = write_cmyk(tmp_path / "job.tif", ramp(8, 4, rng), resolution=(600, 600))
        with tifffile.TiffFile(path) as tif:
            tag = tif.pages.first.tags[282]
            at, value_at = tag.offset, tag.valueoffset
        data = bytearray(path.read_bytes())
        data[at + 2:at + 4] = (12).to_bytes(2, "little")  # RATIONAL → DOUBLE: 8 bytes at the same place
        data[value_at:value_at + 8] = np.float64(resolution).tobytes()
        path.write_bytes(bytes(data))
        job = read_tiff(path)
        assert job.dpi == (300.0, 300.0)
        assert any("assumed 300 dpi" in n for n in job.notes)

    def test_grey_tiff_is_not_a_print_job(self, tmp_path):
        path = tmp_path / "scan.tif"
        tifffile.imwrite(path, np.zeros((H, W), np.uint8), photometric="minisblack")
        with pytest.raises(InputError, match=r"scan\.tif: is grey \(BlackIsZero\), not a CMYK print job"):
            read_job(path)


def write_plates(folder: Path, inks: dict[str, np.ndarray], base="job") -> None:
    """tiffsep-style plates: 8-bit grey BlackIsZero, 255 = no ink."""
    folder.mkdir(parents=True, exist_ok=True)
    for ink, coverage in inks.items():
        v = np.rint(255 * (1 - coverage)).astype(np.uint8)
        tifffile.imwrite(folder / f"{base}({ink}).tif", v, photometric="minisblack",
                         resolution=(600, 600), resolutionunit="INCH", metadata=None)


class TestReadPlates:
    @pytest.fixture
    def inks(self, rng):
        names = ["Yellow", "Gold", "Black", "Cyan", "Magenta", "PANTONE%20871%20C"]
        return {n: rng.integers(0, 256, (H, W)).astype(np.float32) / 255 for n in names}

    def test_plate_coverage_is_one_minus_value_over_255(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        job = read_plates(tmp_path / "job(Gold).tif")
        for name, coverage in inks.items():
            got = job.coverage(name.replace("%20", " "))
            np.testing.assert_allclose(got, coverage, atol=COVERAGE_TOL)
        assert job.dpi == (600.0, 600.0)

    def test_print_order_is_cmyk_then_spots_by_file_name(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        assert read_plates(tmp_path / "job(Cyan).tif").names == PROCESS_INKS + ("Gold", "PANTONE 871 C")

    def test_composite_next_to_plates_reads_the_plates(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        composite = tmp_path / "job.tif"
        write_cmyk(composite, np.zeros((4, H, W), np.uint8))
        job = read_job(composite)
        assert "Gold" in job.names
        assert "composite" in job.notes[0]

    def test_base_name_without_file_finds_the_plates(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        assert read_job(tmp_path / "job").names[:4] == PROCESS_INKS

    def test_one_plate_path_gathers_only_its_own_job(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        write_plates(tmp_path, {"Cyan": inks["Cyan"]}, base="other")
        assert len(read_job(tmp_path / "job(Magenta).tif").names) == len(inks)

    def test_plates_of_different_sizes_are_refused(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        tifffile.imwrite(tmp_path / "job(Gold).tif", np.zeros((H + 1, W), np.uint8), photometric="minisblack")
        with pytest.raises(InputError, match=r"job\(Gold\)\.tif: plate is 36 × 25 px but"):
            read_plates(tmp_path / "job(Cyan).tif")

    def test_plate_name_is_the_text_in_the_last_parentheses(self, tmp_path, inks):
        write_plates(tmp_path, {"Cyan": inks["Cyan"], "Gold": inks["Gold"]}, base="card (v2)")
        assert read_job(tmp_path / "card (v2)(Gold).tif").names == ("Cyan", "Gold")

    def test_explicit_plate_list_is_read_as_given(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        job = read_plates([tmp_path / "job(Gold).tif", tmp_path / "job(Black).tif"])
        assert job.names == ("Black", "Gold")

    def test_colour_image_as_plate_is_refused(self, tmp_path, rng):
        write_cmyk(tmp_path / "job(Gold).tif", ramp(8, 4, rng))
        with pytest.raises(InputError, match="one grey channel"):
            read_plates([tmp_path / "job(Gold).tif"])

    def test_missing_plate_is_a_missing_file_even_beside_other_plates(self, tmp_path, inks):
        write_plates(tmp_path, inks)
        with pytest.raises(InputError, match=r"job\(Silver\)\.tif: no such file"):
            read_job(tmp_path / "job(Silver).tif")
