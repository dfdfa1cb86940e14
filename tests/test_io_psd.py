"""Photoshop documents (PSD, PSB) as jobs: real files from psd-tools' test suite and documents built
here byte by byte from the Adobe Photoshop File Formats Specification (not by psd-tools, the reader
under test)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from inkproof.errors import InputError
from inkproof.io import read_job
from inkproof.io.photoshop import ChannelDisplay, ChannelKind, build_image_resources
from inkproof.job import PROCESS_INKS, SpotHint
from inkproof.resources import profiles_dir

DATA = Path(__file__).parent / "data" / "psd"
MODES = {"Bitmap": 0, "Grayscale": 1, "Indexed": 2, "RGB": 3, "CMYK": 4, "Multichannel": 7, "Duotone": 8,
         "Lab": 9}


def resource(rid: int, payload: bytes) -> bytes:
    """One image resource block (specification, "Image Resource Blocks"): 8BIM, id, empty Pascal name
    padded to even, size, data padded to even."""
    return b"8BIM" + struct.pack(">H", rid) + b"\0\0" + struct.pack(">I", len(payload)) + payload + \
        (b"\0" if len(payload) % 2 else b"")


def resolution(dpi: float) -> bytes:
    """Resource 1005 ResolutionInfo: 16.16 fixed pixels per inch, shown in pixels per inch."""
    fixed = int(round(dpi * 65536))
    return resource(1005, struct.pack(">IHHIHH", fixed, 1, 1, fixed, 1, 1))


def write_psd(path: Path, stored: np.ndarray, *, mode: str = "CMYK", resources: bytes = b"",
              version: int = 1, depth: int | None = None, compression: int = 0) -> Path:
    """A flat PSD (version 1) or PSB (version 2): header, empty colour-mode data, ``resources``, an
    empty layer-and-mask section, planar image data of ``stored`` (C × H × W uint8/uint16, the values
    as Photoshop stores them: 0 = solid ink), raw (``compression`` 0) or deflated (2, ZIP)."""
    c, h, w = stored.shape
    depth = depth or (16 if stored.dtype == np.uint16 else 8)
    header = b"8BPS" + struct.pack(">H", version) + bytes(6) + struct.pack(">HIIHH", c, h, w, depth, MODES[mode])
    layers = struct.pack(">I" if version == 1 else ">Q", 0)
    pixels = stored.astype(">u2" if depth == 16 else np.uint8).tobytes()
    if compression == 2:
        import zlib
        pixels = zlib.compress(pixels)
    path.write_bytes(header + struct.pack(">I", 0) + struct.pack(">I", len(resources)) + resources
                     + layers + struct.pack(">H", compression) + pixels)
    return path


@pytest.fixture
def planes(rng):
    """Stored 16-bit values of C, M, Y, K, Gold and a mask channel, 0 = solid ink."""
    return rng.integers(0, 65536, (6, 9, 13)).astype(np.uint16)


GOLD_HINT = SpotHint("Lab", (72.0, 4.0, 48.0), 0.8)
MASK = ChannelDisplay(ChannelKind.ALPHA, SpotHint("RGB", (1.0, 0.0, 0.0), 0.5))


def gold_psd(path: Path, planes: np.ndarray, *, version: int = 1) -> Path:
    icc = (profiles_dir() / "press" / "FOGRA39.icc").read_bytes()
    res = build_image_resources(["Gold", "Cutout"], [GOLD_HINT, MASK]) + resolution(600) + resource(1039, icc)
    return write_psd(path, planes, resources=res, version=version)


class TestCmykWithSpots:
    @pytest.mark.parametrize("version,suffix", [(1, ".psd"), (2, ".psb")])
    def test_every_channel_is_one_minus_value_over_max(self, tmp_path, planes, version, suffix):
        job = read_job(gold_psd(tmp_path / f"card{suffix}", planes, version=version))
        assert job.names == PROCESS_INKS + ("Gold",)
        for i, sep in enumerate(job.separations):
            np.testing.assert_allclose(sep.coverage, 1.0 - planes[i] / 65535.0, atol=1e-6)
            assert sep.coverage.dtype == np.float32

    def test_display_info_becomes_the_spot_hint_and_masks_are_dropped(self, tmp_path, planes):
        job = read_job(gold_psd(tmp_path / "card.psd", planes))
        gold = job.spots[0]
        assert gold.hint.color_space == "Lab" and gold.hint.solidity == pytest.approx(0.8)
        np.testing.assert_allclose(gold.hint.values, GOLD_HINT.values, atol=0.01)
        assert any("'Cutout' is a Photoshop alpha channel" in n for n in job.notes)

    def test_resolution_and_embedded_profile_are_the_documents(self, tmp_path, planes):
        job = read_job(gold_psd(tmp_path / "card.psd", planes))
        assert job.dpi == (600.0, 600.0)
        assert job.icc_profile == (profiles_dir() / "press" / "FOGRA39.icc").read_bytes()
        assert "FOGRA39" in job.icc_description

    def test_unnamed_spot_takes_spot_names(self, tmp_path, rng):
        path = write_psd(tmp_path / "x.psd", rng.integers(0, 256, (5, 4, 4)).astype(np.uint8))
        with pytest.raises(InputError, match=r"x\.psd: spot channel\(s\) 1 have no name.*--spot-names"):
            read_job(path)
        assert read_job(path, spot_names=["Silver"]).names == PROCESS_INKS + ("Silver",)

    def test_psd_tools_cmyk_spot_document(self):
        """psd-tools' cmyk-spot.psd (Photoshop): a white CMYK page with three spot channels."""
        job = read_job(DATA / "cmyk-spot.psd")
        assert job.names == PROCESS_INKS + ("blue", "fluorescent pink", "yellow")
        assert job.shape == (637, 640) and job.dpi == (300.0, 300.0)
        assert all(float(job.coverage(p).max()) == 0.0 for p in PROCESS_INKS)  # stored 255: no ink
        blue = job.coverage("blue")
        assert 0.2 < float(blue.mean()) < 0.4 and float(blue.max()) > 0.99  # ink where the channel is dark
        hint = job.spots[0].hint  # DisplayInfo: RGB 0, 120, 191 (0–255)
        assert hint.color_space == "RGB"
        np.testing.assert_allclose(np.array(hint.values) * 255, (0, 120, 191), atol=0.01)


class TestOtherModes:
    def test_multichannel_channels_are_plates_process_names_first(self, tmp_path, rng):
        stored = rng.integers(0, 256, (3, 4, 6)).astype(np.uint8)
        res = build_image_resources(["Gold", "Black", "Cyan"], [])
        job = read_job(write_psd(tmp_path / "m.psd", stored, mode="Multichannel", resources=res))
        assert job.names == ("Cyan", "Black", "Gold")
        np.testing.assert_allclose(job.coverage("Gold"), 1 - stored[0] / 255.0, atol=1e-6)
        np.testing.assert_allclose(job.coverage("Cyan"), 1 - stored[2] / 255.0, atol=1e-6)

    def test_psd_tools_multichannel_document_prints_every_channel(self):
        job = read_job(DATA / "4x4_16bit_multichannel.psd")
        assert job.names == ("Alpha 1", "Alpha 2", "Alpha 3") and job.shape == (4, 4)
        assert any("every channel of a Multichannel document is a plate" in n for n in job.notes)

    def test_grayscale_is_the_black_plate(self, tmp_path, rng):
        stored = rng.integers(0, 256, (1, 3, 3)).astype(np.uint8)
        job = read_job(write_psd(tmp_path / "g.psd", stored, mode="Grayscale"))
        assert job.names == ("Black",)
        np.testing.assert_allclose(job.coverage("Black"), 1 - stored[0] / 255.0, atol=1e-6)

    def test_rgb_document_is_converted_to_the_press(self):
        job = read_job(DATA / "16bit5x5.psb")
        assert job.names == PROCESS_INKS and job.shape == (5, 5)
        assert job.notes[0].startswith("RGB job: converted to the press (FOGRA39)")

    def test_duotone_is_refused_saying_what_to_do(self):
        with pytest.raises(InputError, match=r"4x4_8bit_duotone\.psd: is a Duotone document.*Multichannel"):
            read_job(DATA / "4x4_8bit_duotone.psd")

    @pytest.mark.parametrize("mode,text", [("Lab", "Lab document"), ("Indexed", "Indexed-colour"),
                                           ("Bitmap", "Bitmap")])
    def test_unsupported_modes_are_one_line_refusals(self, tmp_path, mode, text):
        path = write_psd(tmp_path / "x.psd", np.zeros((3, 2, 2), np.uint8), mode=mode)
        with pytest.raises(InputError, match=rf"x\.psd: is an? {text}"):
            read_job(path)

    def test_32_bit_document_is_refused(self, tmp_path):
        path = write_psd(tmp_path / "hdr.psd", np.zeros((4, 2, 2), np.uint16), depth=32)
        with pytest.raises(InputError, match=r"hdr\.psd: is a 32-bit"):
            read_job(path)


class TestDamage:
    def test_truncated_image_data_is_one_line(self, tmp_path, planes):
        path = gold_psd(tmp_path / "cut.psd", planes)
        data = path.read_bytes()
        path.write_bytes(data[:-500])
        with pytest.raises(InputError, match=r"cut\.psd: truncated Photoshop document \(image data") as e:
            read_job(path)
        assert "\n" not in str(e.value)

    @pytest.mark.parametrize("keep", [0.3, 0.999])
    def test_cut_short_rle_document_is_refused_not_padded_with_ink(self, tmp_path, keep):
        """psd-tools pads a cut-short RLE section; read as it is, the lost rows would be solid ink."""
        data = (DATA / "cmyk-spot.psd").read_bytes()
        path = tmp_path / "cut.psd"
        path.write_bytes(data[: int(len(data) * keep)])
        with pytest.raises(InputError, match=r"cut\.psd: truncated Photoshop document"):
            read_job(path)

    def test_zip_document_reads_and_a_damaged_one_is_one_line(self, tmp_path, planes, capfd):
        good = write_psd(tmp_path / "zip.psd", planes, compression=2)
        np.testing.assert_allclose(read_job(good, spot_names=["Gold", "Mask"]).coverage("Gold"),
                                   1 - planes[4] / 65535.0, atol=1e-6)
        data = bytearray(good.read_bytes())
        data[-40:-20] = bytes(20)  # the deflate stream's end overwritten
        bad = tmp_path / "bad.psd"
        bad.write_bytes(bytes(data))
        with pytest.raises(InputError, match=r"bad\.psd: truncated or damaged Photoshop document \(PSDDecomp"):
            read_job(bad, spot_names=["Gold", "Mask"])
        assert capfd.readouterr().err == ""  # psd-tools' own complaint is not printed

    def test_truncated_header(self, tmp_path):
        path = tmp_path / "h.psd"
        path.write_bytes(b"8BPS\0\1" + bytes(8))
        with pytest.raises(InputError, match=r"h\.psd: truncated Photoshop document"):
            read_job(path)

    def test_damaged_size(self, tmp_path):
        path = write_psd(tmp_path / "z.psd", np.zeros((4, 1, 1), np.uint8))
        data = bytearray(path.read_bytes())
        data[14:18] = struct.pack(">I", 0)
        path.write_bytes(bytes(data))
        with pytest.raises(InputError, match=r"z\.psd: damaged PSD header: 1 × 0 px"):
            read_job(path)


def test_cli_proofs_a_psd_with_a_gold_channel(tmp_path, planes):
    from inkproof.cli import main
    import io

    job = gold_psd(tmp_path / "card.psd", planes)
    out, err = io.StringIO(), io.StringIO()
    code = main(["proof", str(job), "-o", str(tmp_path / "card.png"), "--env", "studio", "--cube-size", "16"],
                stdout=out, stderr=err)
    assert code == 0, err.getvalue()
    assert "inks Cyan, Magenta, Yellow, Black, Gold" in out.getvalue()
    assert (tmp_path / "card.png").stat().st_size > 0
