"""Damaged jobs through the CLI: the issue #15 R3 reproductions, and a bounded seeded mutation run.

Every damaged file is made here by patching bytes of ``examples/card.tif`` (or the other example
inputs, ``tests/fuzz_helpers.py``); nothing damaged is committed.
"""

from __future__ import annotations

import io
import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tifffile

import fuzz_helpers
from inkproof.cli import main
from inkproof.errors import InputError
from inkproof.io import read_tiff

ROOT = Path(__file__).resolve().parent.parent
#: The CI run: the seed of benchmarks/fuzz_cli.py --quick (its size is QUICK_COUNT there).
FUZZ_SEED = 15


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    return main(list(argv), stdout=out, stderr=err), out.getvalue(), err.getvalue()


def card_tag(code: int) -> tifffile.TiffTag:
    with tifffile.TiffFile(fuzz_helpers.CARD) as tif:
        return tif.pages.first.tags[code]


def patched_card(tmp_path: Path, name: str, offset: int, fmt: str, value: int) -> Path:
    """examples/card.tif with one little-endian field at ``offset`` overwritten."""
    data = bytearray(fuzz_helpers.CARD.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    path = tmp_path / name
    path.write_bytes(bytes(data))
    return path


def _spp_as_byte(tmp):  # SamplesPerPixel's type SHORT (3) → BYTE (1): tifffile got bytes, not a count
    return patched_card(tmp, "spp-type.tif", card_tag(277).offset + 2, "<H", 1), r"SamplesPerPixel \(277\) is stored as BYTE"


def _width_max(tmp):
    return patched_card(tmp, "width.tif", card_tag(256).valueoffset, "<I", 0xFFFFFFFF), r"ImageWidth \(256\) is 4294967295 px"


def _height_max(tmp):
    return patched_card(tmp, "height.tif", card_tag(257).valueoffset, "<I", 0xFFFFFFFF), r"ImageLength \(257\) is 4294967295 px"


def _rows_per_strip_0(tmp):
    return patched_card(tmp, "rps.tif", card_tag(278).valueoffset, "<I", 0), r"RowsPerStrip \(278\) is 0"


R3 = {"samples-per-pixel-type": _spp_as_byte, "width-0xffffffff": _width_max,
      "height-0xffffffff": _height_max, "rows-per-strip-0": _rows_per_strip_0}


@pytest.mark.parametrize("damage", sorted(R3))
@pytest.mark.parametrize("command", ["proof", "preflight"])
def test_issue15_r3_damaged_card_is_one_line_error_naming_the_file(tmp_path, damage, command):
    job, problem = R3[damage](tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    argv = (["proof", str(job), "-o", str(out / "p.png")] if command == "proof"
            else ["preflight", str(job), "--format", "json", "-o", str(out / "r.json")])
    code, _, err = run(*argv)
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("inkproof: error: ")
    assert f"{job}: " in lines[0]
    assert re.search(problem, lines[0]), lines[0]
    assert list(out.iterdir()) == []


def test_issue15_r3_damaged_card_in_a_batch_is_an_error_row_and_the_rest_is_proofed(tmp_path):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    _spp_as_byte(jobs)
    (jobs / "card.tif").write_bytes(fuzz_helpers.CARD.read_bytes())
    code, _, err = run("batch", str(jobs), "-o", str(tmp_path / "out"), "--env", "studio")
    rows = {Path(r["file"]).name: r for r in json.loads((tmp_path / "out" / "batch.json").read_text())["rows"]}
    assert rows["card.tif"]["status"] == "ok"
    assert rows["spp-type.tif"]["status"] == "error"
    assert "SamplesPerPixel" in rows["spp-type.tif"]["error"]
    assert "Traceback" not in err


def test_damaged_first_strip_is_one_line_on_stderr_with_nothing_from_libpng(tmp_path):
    """The band writer used to open its PNG before the first band was decoded; the decode error then
    closed an empty PNG and libpng printed "No IDATs written into file" to file descriptor 2 before
    inkproof's own line (found by the seeded run). Judged as the fuzz run judges: fd 2 captured."""
    data = bytearray(fuzz_helpers.CARD.read_bytes())
    start = card_tag(273).value[0]
    data[start + 2:start + 40] = bytes(range(38))  # past the zlib header: a bad deflate stream
    m = fuzz_helpers.Mutant(0, 0, "card", "strip 0 garbled", {"in/card.tif": bytes(data)}, "in/card.tif",
                            ("proof", "{sandbox}/in/card.tif", "-o", "{sandbox}/out/proof.png", "--stream", "always"), "out/proof.png")
    (tmp_path / "sandbox").mkdir()
    outcome = fuzz_helpers.run_in_process(m, tmp_path / "sandbox", tmp_path)
    assert outcome.kind == "error", outcome.reason
    assert outcome.stderr.count("\n") == 1 and "cannot decode strip 0" in outcome.stderr
    assert "libpng" not in outcome.stderr


def test_image_over_the_whole_page_pixel_cap_is_image_too_large(tmp_path):
    """A tiled card (not bandable) claiming 2^15 × 2^14 px: refused before any decode."""
    path = tmp_path / "big.tif"
    tifffile.imwrite(path, np.zeros((16, 16, 4), np.uint8), photometric="separated", tile=(16, 16))
    data = bytearray(path.read_bytes())
    with tifffile.TiffFile(path) as tif:
        tags = tif.pages.first.tags
        struct.pack_into("<I" if tags[256].dtype == 4 else "<H", data, tags[256].valueoffset, 2**15)
        struct.pack_into("<I" if tags[257].dtype == 4 else "<H", data, tags[257].valueoffset, 2**14)
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"big\.tif: image too large to read whole: 32768 × 16384 px"):
        read_tiff(path)


def test_seeded_mutation_run_has_no_other_outcome():
    """benchmarks/fuzz_cli.py --quick in a process of its own: 40 mutants (card proof and preflight,
    a plate, the test PDF, the press profile) in-process, 2 again as separate processes. Each must
    be a valid proof or a one-line error naming the file, with no stray file and under 2 GB RSS."""
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "fuzz_cli.py"), "--quick",
                           "--seed", str(FUZZ_SEED)], capture_output=True, text=True, cwd=ROOT, timeout=900)
    out, err = proc.stdout, proc.stderr
    lines = out.strip().splitlines()
    assert lines, err[-2000:]
    result = json.loads(lines[-1])
    print(lines[-2])  # the counts: tried / clean error / valid proof / other
    assert result["other"] == 0, "\n".join(result["others"])
    assert result["tried"] == result["count"] + result["subprocess_runs"]
    assert result["clean_error"] > 0 and result["valid_proof"] > 0  # both kinds of outcome were exercised
    peak_mb = max(result["in_process_peak_rss_mb"], result["children_peak_rss_mb"])
    assert peak_mb * 2**20 < fuzz_helpers.MAX_RSS_BYTES
    assert proc.returncode == 0, err[-2000:]
