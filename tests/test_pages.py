"""``--pages`` for proof and batch, and batch's inputs: globs filtering the named folders, each job
once, outputs mirrored under -o so no two rows write one file, and a row for every page."""

from __future__ import annotations

import io
import json
import re
import shlex
import shutil
from pathlib import Path

import pytest

from inkproof.cli import ExitStatus, main
from pdf_pages import write_pages_pdf

pytest.importorskip("pymupdf", reason="PDF input needs PyMuPDF")
ROOT = Path(__file__).resolve().parent.parent
#: Three pages told apart by their size at 72 dpi (1 pt = 1 px).
MEDIA = [(0, 0, 100, 80), (0, 0, 60, 80), (0, 0, 100, 50)]
GOLD_SQUARE = "/S cs 1 scn 10 10 40 40 re f"


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    return main(list(argv), stdout=out, stderr=err), out.getvalue(), err.getvalue()


def three_pages(path: Path, media=MEDIA) -> Path:
    return write_pages_pdf(path, [GOLD_SQUARE] * 3, media=media)


def size(png: Path) -> tuple[int, int]:
    from PIL import Image
    with Image.open(png) as im:
        return im.size


def rows(out: Path) -> list[dict]:
    return json.loads((out / "batch.json").read_text())["rows"]


# --- proof ---------------------------------------------------------------------------------------

def test_proof_pages_writes_one_file_per_selected_page_named_p_n(tmp_path):
    from inkproof.output import read_settings

    pdf = three_pages(tmp_path / "doc.pdf")
    code, out, err = run("proof", str(pdf), "--pages", "1,3", "--dpi", "72", "--env", "studio", "-o",
                         str(tmp_path / "doc.png"))
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["doc-p1.png", "doc-p3.png"]
    assert size(tmp_path / "doc-p1.png") == (100, 80) and size(tmp_path / "doc-p3.png") == (100, 50)
    assert read_settings(tmp_path / "doc-p3.png")["page"] == 3
    assert len(out.strip().splitlines()) == 2 and "doc-p3.png: 100×50 px" in out


def test_one_selected_page_keeps_the_output_name_and_page_is_an_alias(tmp_path):
    pdf = three_pages(tmp_path / "doc.pdf")
    for option in ("--page", "--pages"):
        target = tmp_path / f"two{option}.png"
        assert run("proof", str(pdf), option, "2", "--dpi", "72", "--env", "studio", "-o", str(target))[0] == 0
        assert size(target) == (60, 80)
    assert not list(tmp_path.glob("*-p2.png"))


def test_proof_pages_all_proofs_every_page(tmp_path):
    pdf = three_pages(tmp_path / "doc.pdf")
    assert run("proof", str(pdf), "--pages", "all", "--dpi", "72", "--env", "studio", "-o",
               str(tmp_path / "all.png"))[0] == 0
    assert [size(tmp_path / f"all-p{n}.png") for n in (1, 2, 3)] == [(100, 80), (60, 80), (100, 50)]


@pytest.mark.parametrize("spec, words", [("9", "page 9 is out of range: the PDF has 3 pages"),
                                         ("2-7", "page 7 is out of range"),
                                         ("3-1", "runs backwards")])
def test_pages_past_the_end_or_backwards_are_one_line_naming_the_file_and_the_selection(tmp_path, spec, words):
    pdf = three_pages(tmp_path / "doc.pdf")
    code, _, err = run("proof", str(pdf), "--pages", spec, "-o", str(tmp_path / "x.png"))
    assert code == ExitStatus.BAD_INPUT
    assert err.strip() == f"inkproof: error: {pdf}: --pages {spec}: " + err.split(f"--pages {spec}: ", 1)[1].strip()
    assert words in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.png"))


def test_malformed_pages_is_a_usage_error(tmp_path):
    code, _, err = run("proof", "doc.pdf", "--pages", "1,x", "-o", str(tmp_path / "x.png"))
    assert code == ExitStatus.BAD_INPUT and "expected pages like 1,3-5" in err


def test_a_raster_job_has_one_page(tmp_path, examples_dir):
    code, _, err = run("proof", str(examples_dir / "card.tif"), "--pages", "2", "-o", str(tmp_path / "x.png"))
    assert code == ExitStatus.BAD_INPUT and "card.tif: --pages 2" in err and "one page" in err


def test_pdf_with_no_pages_is_refused_by_proof(tmp_path):
    pdf = write_pages_pdf(tmp_path / "none.pdf", [])
    code, _, err = run("proof", str(pdf), "-o", str(tmp_path / "x.png"))
    assert code == ExitStatus.BAD_INPUT and err.strip() == f"inkproof: error: {pdf}: the PDF has no pages"


# --- batch ---------------------------------------------------------------------------------------

def test_batch_has_a_row_for_every_page_and_every_input(tmp_path):
    """A PDF with no pages is an error row and a console line; a page that cannot be proofed (here
    50000 pt square: past the raster limit at 72 dpi) is that page's error row, and the pages
    around it are proofed. ``--pages`` selects the pages of every PDF."""
    bad = three_pages(tmp_path / "bad.pdf", media=[MEDIA[0], (0, 0, 50000, 50000), MEDIA[2]])
    none = write_pages_pdf(tmp_path / "none.pdf", [])
    out = tmp_path / "out"
    code, stdout, err = run("batch", str(bad), str(none), "-o", str(out), "--dpi", "72", "--env", "studio",
                            "--jobs", "1")
    assert code == ExitStatus.FAILED
    got = [(Path(r["file"]).name, r["page"], r["status"]) for r in rows(out)]
    assert got == [("bad.pdf", 1, "ok"), ("bad.pdf", 2, "error"), ("bad.pdf", 3, "ok"), ("none.pdf", None, "error")]
    assert err.splitlines().count(f"inkproof: error: {none}: the PDF has no pages") == 1
    assert any(line.startswith(f"inkproof: error: {bad}: page 2 at 72 dpi") for line in err.splitlines())
    assert sorted(p.name for p in out.glob("*.png")) == ["bad-p1.png", "bad-p3.png"]
    assert "2 proofed, 0 up to date, 2 failed" in stdout

    sel = tmp_path / "sel"
    code, stdout, err = run("batch", str(bad), "-o", str(sel), "--pages", "3", "--dpi", "72", "--env", "studio",
                            "--jobs", "1")
    assert code == 0 and [(r["page"], r["status"]) for r in rows(sel)] == [(3, "ok")], err
    code, _, err = run("batch", str(bad), "-o", str(tmp_path / "past"), "--pages", "9", "--jobs", "1")
    assert code == ExitStatus.FAILED and f"{bad}: --pages 9: page 9 is out of range: the PDF has 3 pages" in err


def test_a_glob_beside_a_folder_filters_it_and_each_job_is_counted_once(tmp_path, examples_dir, monkeypatch):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    shutil.copy(examples_dir / "card.tif", jobs / "card.tif")
    three_pages(jobs / "doc.pdf")
    monkeypatch.chdir(tmp_path)
    shutil.copy(examples_dir / "card.tif", tmp_path / "noname.tif")  # in the current folder: not an input
    out = tmp_path / "out"
    code, stdout, err = run("batch", "jobs/", "*.tif", "jobs/card.tif", "./jobs/card.tif", "-o", str(out),
                            "--env", "studio", "--jobs", "1")
    assert code == 0, err
    assert [(r["file"], r["status"]) for r in rows(out)] == [("jobs/card.tif", "ok")]
    assert "1 proofed" in stdout and not err
    code, _, err = run("batch", "jobs/", "*.png", "-o", str(tmp_path / "none"))
    assert code == ExitStatus.BAD_INPUT and "no job file in jobs/ matches '*.png'" in err


def test_jobs_sharing_a_stem_mirror_their_folders_under_the_output(tmp_path, examples_dir):
    """``batch jobs2/a jobs2/b``, each with a card.tif: the folders below their common one (jobs2) are
    mirrored under -o, two rows, two files; a re-run finds both up to date."""
    for sub in ("a", "b"):
        (tmp_path / "jobs2" / sub).mkdir(parents=True)
    shutil.copy(examples_dir / "card.tif", tmp_path / "jobs2" / "a" / "card.tif")
    shutil.copy(examples_dir / "job-no-metal.tif", tmp_path / "jobs2" / "b" / "card.tif")
    out = tmp_path / "proofs2"
    args = ("batch", str(tmp_path / "jobs2" / "a"), str(tmp_path / "jobs2" / "b"), "-o", str(out), "--env", "studio",
            "--jobs", "2")
    code, stdout, err = run(*args)
    assert code == 0 and "2 proofed" in stdout, err
    outputs = [r["output"] for r in rows(out)]
    assert outputs == [str(out / "a" / "card.png"), str(out / "b" / "card.png")]
    assert (out / "a" / "card.png").read_bytes() != (out / "b" / "card.png").read_bytes()
    assert "0 proofed, 2 up to date" in run(*args)[1]


def test_output_names_are_unique_whatever_the_inputs_share():
    from inkproof.batch import output_names

    files = [Path("/j/a/card.tif"), Path("/j/b/card.tif"), Path("/j/b/card.pdf"), Path("/j/b/Card.TIF"),
             Path("/j/b/deep/x.tif")]
    names = output_names(files)
    assert names == {"/j/a/card.tif": "a/card", "/j/b/card.tif": "b/card.tif", "/j/b/card.pdf": "b/card.pdf",
                     "/j/b/Card.TIF": "b/Card.TIF-2", "/j/b/deep/x.tif": "b/deep/x"}  # case-insensitive disks
    assert output_names([Path("/j/a/card.tif"), Path("/j/a/plain.tif")]) == {"/j/a/card.tif": "card",
                                                                           "/j/a/plain.tif": "plain"}
    assert len({n.casefold() for n in names.values()}) == len(files)


def test_the_readme_batch_glob_example_runs_as_written(tmp_path, examples_dir, monkeypatch):
    """The README's ``batch examples/ '*.tif'`` line, run as written in a copy of the repository's
    examples/ with a PDF added: the TIFFs are proofed, the PDF is not."""
    line = next(l for l in (ROOT / "README.md").read_text().splitlines() if l.startswith("inkproof batch "))
    argv = shlex.split(line.split("#")[0])[1:]
    assert "'*.tif'" in line and "examples/" in argv
    shutil.copytree(examples_dir, tmp_path / "examples", ignore=shutil.ignore_patterns("frames", "card-plates"))
    three_pages(tmp_path / "examples" / "extra.pdf")
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(*argv, "--env", "studio")
    assert code == 0, err
    out = Path(argv[argv.index("-o") + 1])
    tiffs = sorted(p.stem for p in (tmp_path / "examples").glob("*.tif"))
    assert sorted(Path(r["file"]).stem for r in rows(out)) == tiffs and "extra" not in tiffs
    assert re.search(rf"{len(tiffs)} proofed", stdout)


# --- view ----------------------------------------------------------------------------------------

def test_view_pages_serves_the_first_selected_page_and_switches_among_them(tmp_path):
    """``view doc.pdf --pages 1,3``: the scene lists the selection and shows page 1; ``api/page``
    (what the page picker posts) switches to page 3 (its size at view resolution), and a page not
    selected is a 400 with one line, the page shown unchanged."""
    import http.client

    from inkproof.web.server import ViewServer

    pdf = three_pages(tmp_path / "doc.pdf")
    server = ViewServer.for_job(pdf, {"pages": "1,3", "view_dpi": 72.0, "env": "studio"}, out_dir=tmp_path,
                                webcam=False).start()
    try:
        scene = server.scene()
        assert (scene["page"], scene["pages"]) == (1, [1, 3]) and server.static.job.shape == (80, 100)

        def post(body: dict):
            conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
            conn.request("POST", f"/t/{server.token}/api/page", body=json.dumps(body),
                         headers={"Content-Type": "application/json"})
            r = conn.getresponse()
            data = r.read().decode()
            answer = (r.status, json.loads(data) if r.status == 200 else data)
            conn.close()
            return answer

        status, scene = post({"page": 3})
        assert status == 200 and scene["page"] == 3 and scene["version"] > 1
        assert server.static.job.shape == (50, 100)
        status, answer = post({"page": 2})
        assert status == 400 and "must be one of the pages shown (1, 3)" in answer
        assert server.scene()["page"] == 3
    finally:
        server.stop()
