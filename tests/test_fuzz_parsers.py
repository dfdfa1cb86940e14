"""Property-based tests of the byte parsers (issue #15): for arbitrary or mutated bytes each either
returns a valid result or raises the project's bad-input error (``InkproofError``: ``InputError``,
``ProfileError``) — never a TypeError, IndexError, ZeroDivisionError, MemoryError or a hang.

Inputs are real files (the shipped FOGRA39 profile, ``examples/card.tif``, the FOGRA39L
characterisation data, the ColorChecker CxF) with hypothesis-chosen damage — truncation, bytes set
at chosen positions (mostly in the headers, where the structure is), spliced junk — and plain
random bytes. Sizes are bounded by the source files; example counts are modest and derandomized
(the same examples every run, no example database), so the suite stays fast and repeatable.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inkproof.color import icc
from inkproof.color.cgats import read_cgats
from inkproof.color.clut import ClutTransform
from inkproof.color.cxf import read_cxf
from inkproof.errors import InkproofError
from inkproof.io import photoshop, read_tiff
from inkproof.io.tiff import MAX_SAMPLES, MAX_SIDE, TiffHeader, parse_tiff_header
from inkproof.job import Job, SpotHint

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data"
FOGRA39 = (ROOT / "profiles" / "press" / "FOGRA39.icc").read_bytes()
CARD = (ROOT / "examples" / "card.tif").read_bytes()
TI3 = (DATA / "characterization" / "FOGRA39L.ti3").read_bytes()[:6000]  # header + ~70 patches
CXF = (DATA / "cxf" / "colorchecker_ohta.cxf").read_bytes()
RESOURCES = photoshop.build_image_resources(
    ["Gold", "Silber"], [SpotHint("Lab", (72.0, 6.0, 48.0), 1.0), SpotHint("CMYK", (0.1, 0.2, 0.9, 0.0), 0.5)])

#: Examples per test: 60 (25 for the slow ones) in CI; INKPROOF_FUZZ_EXAMPLES=N runs N (and N/2.4)
#: for a longer search, still derandomized.
EXAMPLES = int(os.environ.get("INKPROOF_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FUZZ_SLOW = settings(FUZZ, max_examples=max(1, EXAMPLES * 5 // 12))


@st.composite
def mutated(draw, source: bytes, hot: int):
    """``source`` damaged: truncated, 1–8 bytes set (three in four within the first ``hot`` bytes),
    or a run of junk spliced in; sometimes two of these."""
    data = bytearray(source)
    for _ in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(["truncate", "set", "set", "splice"]))
        if kind == "truncate":
            data = data[:draw(st.integers(0, len(data) - 1))]
        elif kind == "set" and data:
            for _ in range(draw(st.integers(1, 8))):
                limit = min(hot, len(data)) if draw(st.integers(0, 3)) else len(data)
                pos = draw(st.integers(0, limit - 1))
                data[pos] = draw(st.integers(0, 255))
        else:
            pos = draw(st.integers(0, len(data)))
            data[pos:pos + draw(st.integers(0, 16))] = draw(st.binary(max_size=32))
        if not data:
            break
    return bytes(data)


def read_or_error(reader, data: bytes, suffix: str):
    """``reader(path)`` on ``data`` written to a temporary file (hypothesis runs many examples per
    test: no tmp_path): its result, or None after an ``InkproofError`` naming the file."""
    f = tempfile.NamedTemporaryFile(suffix=suffix, delete=False)
    with f:
        f.write(data)
    path = Path(f.name)
    try:
        return reader(path)
    except InkproofError as e:
        assert path.name in str(e)
        return None
    finally:
        path.unlink()


# --------------------------------------------------------------------------------------------
# ICC profiles


@FUZZ_SLOW
@given(mutated(FOGRA39, hot=1024))
def test_icc_lut_parser_gives_a_transform_or_a_profile_error(data):
    """The float CLUT reader: a profile it accepts evaluates to finite-shape Lab; else ProfileError."""
    try:
        t = ClutTransform(data, name="fuzz")
    except InkproofError:
        return
    lab = t.cmyk_to_lab(np.array([[0, 0, 0, 0], [1, 1, 1, 1], [0.3, 0.6, 0.1, 0.2]], np.float32),
                        "relative", engine="numpy")
    assert lab.shape == (3, 3) and lab.dtype == np.float32


@FUZZ_SLOW
@given(mutated(FOGRA39, hot=1024))
def test_icc_bytes_open_through_littlecms_or_give_a_profile_error(data):
    """What ``--press embedded`` and a job's embedded profile go through (LittleCMS via Pillow)."""
    description = icc.profile_description(data)
    assert description is None or isinstance(description, str)
    try:
        profile = icc.press_profile_from_bytes(data, "fuzz", Path("job.tif"))
    except InkproofError as e:
        assert "job.tif" in str(e)
        return
    assert profile.color_space == "CMYK"


@FUZZ
@given(st.binary(max_size=600))
def test_icc_parser_on_random_bytes(data):
    with pytest.raises(InkproofError):
        ClutTransform(data)


# --------------------------------------------------------------------------------------------
# Photoshop image resources (TIFF tag 34377)


def _parse_resources(data: bytes):
    try:
        resources = photoshop.parse_image_resources(data, source="job.tif")
        names = photoshop.channel_names(resources, source="job.tif")
        displays = photoshop.display_info(resources, source="job.tif")
    except InkproofError as e:
        assert str(e).startswith("job.tif: malformed Photoshop image resources")
        return
    assert all(isinstance(n, str) for n in names)
    assert all(0.0 <= d.hint.solidity <= 1.0 for d in displays)


@FUZZ
@given(mutated(RESOURCES, hot=len(RESOURCES)))
def test_photoshop_resources_parse_or_give_an_input_error(data):
    _parse_resources(data)


@FUZZ
@given(st.binary(max_size=300))
def test_photoshop_resources_on_random_bytes(data):
    _parse_resources(b"8BIM" + data if data[:1] == b"\0" else data)


# --------------------------------------------------------------------------------------------
# CGATS and CxF


@FUZZ
@given(mutated(TI3, hot=len(TI3)))
def test_cgats_reader_gives_columns_or_an_input_error(data):
    table = read_or_error(read_cgats, data, ".ti3")
    if table is None:
        return
    lengths = {len(col) for col in table.values()}
    assert len(lengths) == 1 and lengths.pop() > 0


@FUZZ
@given(mutated(CXF, hot=len(CXF)))
def test_cxf_reader_gives_colours_or_an_input_error(data):
    colors = read_or_error(read_cxf, data, ".cxf")
    if colors is None:
        return
    assert colors and any(c.spectra for c in colors)


# --------------------------------------------------------------------------------------------
# TIFF


def _header(data: bytes):
    try:
        return parse_tiff_header(lambda o, n: data[o:o + n], len(data), source="job.tif")
    except InkproofError as e:
        assert str(e).startswith("job.tif: ")
        return None


@FUZZ
@given(mutated(CARD[:2048] + bytes(64), hot=600))
def test_tiff_header_reader_gives_checked_fields_or_an_input_error(data):
    h = _header(data)
    if h is not None:
        assert isinstance(h, TiffHeader)
        assert 1 <= h.width <= MAX_SIDE and 1 <= h.height <= MAX_SIDE and 1 <= h.samples <= MAX_SAMPLES
        assert len(h.bits) == h.samples and 1 <= h.rows_per_strip <= h.height and h.segments >= 1


@FUZZ
@given(st.binary(max_size=400))
def test_tiff_header_reader_on_random_bytes(data):
    _header(data)
    _header(b"II*\0" + data)  # past the magic number, into the directory


@FUZZ_SLOW
@given(mutated(CARD, hot=600))
def test_tiff_reader_gives_a_job_or_an_input_error(data):
    """``read_tiff`` (the tag reader, Photoshop resources, the embedded profile, the strips) on a
    damaged card."""
    job = read_or_error(read_tiff, data, ".tif")
    if job is None:
        return
    assert isinstance(job, Job)
    assert all(s.coverage.dtype == np.float32 and s.coverage.shape == job.shape for s in job.separations)
    assert all(0.0 <= float(s.coverage.min()) and float(s.coverage.max()) <= 1.0 for s in job.separations)
