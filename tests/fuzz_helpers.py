"""Seeded mutants of the example jobs, run through the CLI, and what each run must show (issue #15).

A *mutant* is one damaged copy of an input — ``examples/card.tif`` (proofed, or preflighted),
one plate of ``examples/card-plates``, the test PDF ``tests/data/pdf/pdfa-spots-rgb-fogra39-intent.pdf``,
or ``profiles/press/FOGRA39.icc`` given as ``--press`` — made by a truncation, seeded byte flips, or
an edit of one header field (a TIFF IFD entry's type, count or value; an ICC header field, tag
table entry or AToB tag byte; a PDF number). Every mutant is a pure function of (seed, index), so a
failure is reproduced by its seed and index alone.

Each mutant runs ``inkproof.cli.main`` in a fresh sandbox folder (the process's working directory,
its ``TMPDIR``), with file descriptor 2 captured so that what C libraries print is seen too. A run
is **clean** when it is one of:

* **valid proof**: exit 0 (preflight: 0 or 1, findings), the requested output exists and reads
  back (PNG fully decoded; JSON report parsed), nothing on stderr that looks like a traceback;
* **clean error**: exit 2, stderr exactly one line ``inkproof: error: …`` naming the mutated file,
  no output file;

and in both cases no file appears in the sandbox other than the requested output, ``TMPDIR`` is
left empty and the inputs are unchanged. Anything else — another exit code, an exception out of
``main``, a traceback, a stray or partial file, a run over the time limit — is **other**.

Used by ``tests/test_fuzz_cli.py`` (a bounded CI run) and ``benchmarks/fuzz_cli.py`` (``--count``).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CARD = ROOT / "examples" / "card.tif"
PLATES = ROOT / "examples" / "card-plates"
PDF = ROOT / "tests" / "data" / "pdf" / "pdfa-spots-rgb-fogra39-intent.pdf"
ICC = ROOT / "profiles" / "press" / "FOGRA39.icc"
#: Ink definitions for the test PDF's spot separations (Red, Green, Blue): with them an intact PDF
#: proofs, so a damaged one can fail only for its damage.
PDF_INKS = """\
[Red]
kind = "spot"
lab_d50 = [48.0, 68.0, 48.0]
opacity = 0.9

[Green]
kind = "spot"
lab_d50 = [55.0, -60.0, 30.0]
opacity = 0.9

[Blue]
kind = "spot"
lab_d50 = [30.0, 20.0, -60.0]
opacity = 0.9
"""
#: The targets in the order mutants cycle through them.
TARGETS = ("card", "icc", "card-preflight", "plates", "pdf")
#: Further targets for focused runs (``--targets``): the test PDF through Ghostscript (~2 s a run).
EXTRA_TARGETS = ("pdf-gs",)
#: Seconds one in-process run may take before it counts as a hang (a card proof takes ~1 s).
RUN_TIMEOUT_S = 90
#: Peak resident memory a run may reach (issue #15: "never > 2 GB RSS").
MAX_RSS_BYTES = 2 * 10**9
#: PDF proofs at a low resolution: the page is drawn in full either way, and the run stays fast.
PDF_DPI = "30"

_ERROR_PREFIX = "inkproof: error: "
_TRACEBACK = re.compile(r"Traceback \(most recent call last\)|^\w+Error: ", re.MULTILINE)
_INTERESTING_U32 = (0, 1, 2, 3, 0x7F, 0xFF, 0x100, 0xFFFF, 0x10000, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF)
_INTERESTING_NUMBERS = (b"0", b"-1", b"1", b"99999999", b"4294967296", b"1e308", b"-0.0", b"65535")


@dataclass(frozen=True)
class Mutant:
    """One damaged input and the command that reads it; paths are relative to the sandbox."""

    seed: int
    index: int
    target: str
    mutation: str
    files: dict[str, bytes]  # sandbox-relative path → bytes (the mutated file and its companions)
    mutated: str  # the damaged file: a clean error must name it
    argv: tuple[str, ...]  # "{sandbox}" stands for the sandbox folder
    output: str  # the requested output, sandbox-relative
    targets: tuple[str, ...] = TARGETS  # the cycle ``index`` was taken from

    @property
    def label(self) -> str:
        cycle = "" if self.targets == TARGETS else f" (targets {','.join(self.targets)})"
        return f"seed {self.seed} #{self.index}{cycle} {self.target}: {self.mutation}"


@dataclass
class Outcome:
    """How one run ended: ``kind`` "error" (clean error), "proof" (valid output) or "other"."""

    kind: str
    exit_code: int | None
    reason: str = ""
    stderr: str = ""
    seconds: float = 0.0
    max_rss: int = 0  # bytes, subprocess runs only


@dataclass
class Tally:
    tried: int = 0
    clean_error: int = 0
    valid_proof: int = 0
    other: int = 0
    others: list[str] = field(default_factory=list)

    def add(self, mutant: Mutant, outcome: Outcome, *, how: str = "in-process") -> None:
        self.tried += 1
        if outcome.kind == "error":
            self.clean_error += 1
        elif outcome.kind == "proof":
            self.valid_proof += 1
        else:
            self.other += 1
            self.others.append(f"{mutant.label} [{how}]: exit {outcome.exit_code}: {outcome.reason}")

    def line(self) -> str:
        return (f"fuzz: tried {self.tried} / clean error {self.clean_error} / valid proof "
                f"{self.valid_proof} / other {self.other}")


# --------------------------------------------------------------------------------------------
# Mutations


def truncate(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """Cut the file short: half the time inside its first 4 KiB (header, directory), else anywhere."""
    cut = rng.randrange(1, min(len(data), 4096)) if rng.random() < 0.5 else rng.randrange(1, len(data))
    return data[:cut], f"truncated to {cut} of {len(data)} bytes"


def flip_bytes(data: bytes, rng: random.Random, *, region: tuple[int, int] | None = None) -> tuple[bytes, str]:
    """Set 1–8 bytes to random values, in ``region`` (start, end) or anywhere."""
    lo, hi = region or (0, len(data))
    hi = min(hi, len(data))
    out = bytearray(data)
    spots = []
    for _ in range(rng.randint(1, 8)):
        pos = rng.randrange(lo, hi)
        out[pos] = rng.randrange(256)
        spots.append(f"{pos}={out[pos]:#04x}")
    return bytes(out), "bytes " + ", ".join(spots)


def ifd_entries(data: bytes) -> tuple[str, int, list[tuple[int, int]]]:
    """(byte order, IFD 0 offset, [(tag code, entry offset)]) of a classic TIFF."""
    order = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack_from(order + "I", data, 4)
    (n,) = struct.unpack_from(order + "H", data, ifd)
    return order, ifd, [(struct.unpack_from(order + "H", data, ifd + 2 + 12 * i)[0], ifd + 2 + 12 * i)
                        for i in range(n)]


def tiff_field(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """Change one IFD 0 entry of a classic TIFF: its type, its count or its value/offset."""
    order, _, entries = ifd_entries(data)
    code, at = rng.choice(entries)
    out = bytearray(data)
    what = rng.choice(("type", "count", "value"))
    if what == "type":
        value = rng.randrange(0, 20)
        struct.pack_into(order + "H", out, at + 2, value)
    else:
        value = rng.choice(_INTERESTING_U32) if rng.random() < 0.7 else rng.randrange(2**32)
        struct.pack_into(order + "I", out, at + (4 if what == "count" else 8), value)
    return bytes(out), f"tag {code} {what} := {value}"


def icc_field(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """Change one ICC header field (size, colour space, PCS, tag count), one tag table entry
    (signature, offset, size) or one of the first 64 bytes of the AToB1 tag (channels, grid, offsets)."""
    out = bytearray(data)
    (count,) = struct.unpack_from(">I", data, 128)
    tags = {data[132 + 12 * i:136 + 12 * i]: struct.unpack_from(">II", data, 136 + 12 * i) for i in range(count)}
    kind = rng.choice(("header", "table", "a2b1"))
    if kind == "header":
        name, at = rng.choice((("size", 0), ("colour space", 16), ("pcs", 20), ("tag count", 128)))
        value = rng.choice(_INTERESTING_U32)
        struct.pack_into(">I", out, at, value)
        return bytes(out), f"header {name} := {value:#x}"
    if kind == "table":
        i = rng.randrange(count)
        part, off = rng.choice((("signature", 0), ("offset", 4), ("size", 8)))
        value = rng.choice(_INTERESTING_U32) if rng.random() < 0.7 else rng.randrange(2**32)
        struct.pack_into(">I", out, 132 + 12 * i + off, value)
        return bytes(out), f"tag entry {i} ({data[132 + 12 * i:136 + 12 * i].decode('latin-1')}) {part} := {value:#x}"
    start = tags[b"A2B1"][0]
    pos = start + rng.randrange(64)
    out[pos] = rng.randrange(256)
    return bytes(out), f"A2B1 byte {pos - start} := {out[pos]:#04x}"


def pdf_number(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """Replace one number of the PDF's object syntax (a /Length, /Width, an xref offset …)."""
    numbers = [m for m in re.finditer(rb"(?<=[ /\[\]<>\n\r])-?\d+(?:\.\d+)?(?=[ /\[\]<>\n\r])", data)]
    m = rng.choice(numbers)
    new = rng.choice(_INTERESTING_NUMBERS)
    return data[:m.start()] + new + data[m.end():], f"number {m.group().decode()} at byte {m.start()} := {new.decode()}"


def _mutate(target: str, data: bytes, rng: random.Random) -> tuple[bytes, str]:
    kind = rng.choice(("truncate", "flip", "flip-header", "field"))
    if kind == "truncate":
        return truncate(data, rng)
    if kind == "flip":
        return flip_bytes(data, rng)
    if target == "pdf":
        if kind == "flip-header":  # the header, the xref table and trailer at the end
            return flip_bytes(data, rng, region=rng.choice(((0, 1024), (len(data) - 2048, len(data)))))
        return pdf_number(data, rng)
    if target == "icc":
        if kind == "flip-header":
            return flip_bytes(data, rng, region=(0, 132 + 12 * 16))
        return icc_field(data, rng)
    if kind == "flip-header":  # TIFF: header, directory and the values it points to before the data
        _, ifd, entries = ifd_entries(data)
        return flip_bytes(data, rng, region=(0, ifd + 2 + 12 * len(entries) + 512))
    return tiff_field(data, rng)


def mutant(seed: int, index: int, targets: tuple[str, ...] = TARGETS) -> Mutant:
    """Mutant ``index`` of the run seeded ``seed`` (``targets`` cycle, by default all of ``TARGETS``)."""
    rng = random.Random(seed * 1_000_003 + index)
    target = targets[index % len(targets)]
    out = "out/proof.png"
    if target in ("card", "card-preflight"):
        data, what = _mutate(target, CARD.read_bytes(), rng)
        files = {"in/card.tif": data}
        mutated = "in/card.tif"
        if target == "card":
            argv = ("proof", "{sandbox}/in/card.tif", "-o", "{sandbox}/" + out)
        else:
            out = "out/report.json"
            argv = ("preflight", "{sandbox}/in/card.tif", "--format", "json", "-o", "{sandbox}/" + out)
    elif target == "plates":
        plates = sorted(PLATES.glob("card(*).tif"))
        victim = rng.choice(plates)
        data, what = _mutate(target, victim.read_bytes(), rng)
        files = {f"in/plates/{p.name}": (data if p == victim else p.read_bytes()) for p in plates}
        mutated = f"in/plates/{victim.name}"
        what = f"{victim.name} {what}"
        argv = ("proof", "{sandbox}/in/plates/card(Cyan).tif", "-o", "{sandbox}/" + out)
    elif target in ("pdf", "pdf-gs"):
        data, what = _mutate("pdf", PDF.read_bytes(), rng)
        files = {"in/job.pdf": data, "in/inks.toml": PDF_INKS.encode()}
        mutated = "in/job.pdf"
        argv = ("proof", "{sandbox}/in/job.pdf", "--inks", "{sandbox}/in/inks.toml", "--dpi", PDF_DPI,
                "-o", "{sandbox}/" + out) + (("--pdf-engine", "gs") if target == "pdf-gs" else ())
    else:
        data, what = _mutate(target, ICC.read_bytes(), rng)
        files = {"in/card.tif": CARD.read_bytes(), "in/press.icc": data}
        mutated = "in/press.icc"
        argv = ("proof", "{sandbox}/in/card.tif", "--press", "{sandbox}/in/press.icc", "-o", "{sandbox}/" + out)
    return Mutant(seed, index, target, what, files, mutated, argv, out, targets)


# --------------------------------------------------------------------------------------------
# Running and judging


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder``: relative path → SHA-256 of its bytes."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in folder.rglob("*") if p.is_file()}


def prepare(mutant: Mutant, sandbox: Path) -> dict[str, str]:
    """Empty ``sandbox`` (and its tmp/ and out/), write the mutant's inputs; returns the snapshot."""
    for child in sandbox.iterdir():
        shutil.rmtree(child) if child.is_dir() else child.unlink()
    for name in ("tmp", "out"):
        (sandbox / name).mkdir()
    for rel, data in mutant.files.items():
        (sandbox / rel).parent.mkdir(parents=True, exist_ok=True)
        (sandbox / rel).write_bytes(data)
    return _snapshot(sandbox)


def _valid_output(path: Path) -> str:
    """'' if ``path`` is a complete PNG proof / JSON report, else what is wrong with it."""
    if not path.is_file():
        return f"exit 0 but no {path.name}"
    if path.suffix == ".json":
        try:
            report = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as e:
            return f"report is not JSON ({e})"
        return "" if isinstance(report, dict) and report else "report is empty"
    from PIL import Image
    try:
        with Image.open(path) as im:
            im.load()
            if im.width < 1 or im.height < 1 or im.mode not in ("RGB", "RGBA", "I;16", "RGB;16"):
                return f"proof is {im.width}×{im.height} {im.mode}"
    except Exception as e:  # a damaged PNG is this check's finding, whatever Pillow raises
        return f"proof does not decode ({type(e).__name__}: {e})"
    return ""


def judge(mutant: Mutant, exit_code: int | None, stderr: str, sandbox: Path, before: dict[str, str]) -> Outcome:
    """Classify one finished run (see the module docstring)."""
    after = _snapshot(sandbox)
    changed = sorted(k for k in before if after.get(k) != before[k])
    new = sorted(set(after) - set(before))
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    valid_codes = (0, 1) if mutant.argv[0] == "preflight" else (0,)

    def other(reason: str) -> Outcome:
        return Outcome("other", exit_code, reason, stderr)

    if changed:
        return other(f"inputs changed: {changed}")
    if _TRACEBACK.search(stderr):
        return other("traceback on stderr: " + " | ".join(lines[-2:])[:300])
    if exit_code in valid_codes:
        if new != [mutant.output]:
            return other(f"files written: {new} (expected only {mutant.output})")
        problem = _valid_output(sandbox / mutant.output)
        return other(problem) if problem else Outcome("proof", exit_code, stderr=stderr)
    if exit_code == 2:
        if new:
            return other(f"exit 2 but files written: {new}")
        name = Path(mutant.mutated).name
        if len(lines) != 1 or not lines[0].startswith(_ERROR_PREFIX) or name not in lines[0]:
            return other(f"error output is not one line naming {name}: {' | '.join(lines)[:300]}")
        return Outcome("error", exit_code, stderr=stderr)
    return other(f"exit code {exit_code}: {' | '.join(lines)[-300:]}")


class _Hang(BaseException):
    """Raised by the alarm in a run past ``RUN_TIMEOUT_S`` (a BaseException: no handler in inkproof
    may turn it into an error message)."""


@contextlib.contextmanager
def _captured_fd2(into: Path):
    """Point file descriptor 2 (what C libraries and Python's stderr write to) at ``into``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with into.open("wb") as f:
        os.dup2(f.fileno(), 2)
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


def run_in_process(mutant: Mutant, sandbox: Path, scratch: Path) -> Outcome:
    """Run ``mutant`` through ``inkproof.cli.main`` in this process (cwd and TMPDIR: the sandbox)."""
    from inkproof import cli

    before = prepare(mutant, sandbox)
    argv = [a.replace("{sandbox}", str(sandbox)) for a in mutant.argv]
    err = io.StringIO()
    fd2 = scratch / "fd2.txt"
    cwd = os.getcwd()

    def hang(signum, frame):
        raise _Hang(f"still running after {RUN_TIMEOUT_S} s")

    old = signal.signal(signal.SIGALRM, hang)
    t0 = time.perf_counter()
    code = None
    failure = ""
    try:
        os.chdir(sandbox)
        signal.alarm(RUN_TIMEOUT_S)
        with _captured_fd2(fd2):
            code = cli.main(argv, stdout=io.StringIO(), stderr=err)
    except BaseException as e:  # the finding itself: whatever escapes main
        if isinstance(e, KeyboardInterrupt) and not isinstance(e, _Hang):
            raise
        import traceback
        where = traceback.extract_tb(e.__traceback__)[-1]
        failure = f"{type(e).__name__} out of main: {e} (at {Path(where.filename).name}:{where.lineno})"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        os.chdir(cwd)
    seconds = time.perf_counter() - t0
    stderr = fd2.read_text(errors="replace") + err.getvalue()
    if failure:
        return Outcome("other", None, failure[:400], stderr, seconds)
    outcome = judge(mutant, code, stderr, sandbox, before)
    outcome.seconds = seconds
    return outcome


def run_subprocess(mutant: Mutant, sandbox: Path) -> Outcome:
    """Run ``mutant`` as ``python -m inkproof …`` in a child process; records its peak RSS."""
    before = prepare(mutant, sandbox)
    argv = [a.replace("{sandbox}", str(sandbox)) for a in mutant.argv]
    env = {**os.environ, "TMPDIR": str(sandbox / "tmp"), "PYTHONFAULTHANDLER": "1"}
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err_file:
        proc = subprocess.Popen([sys.executable, "-m", "inkproof", *argv], cwd=sandbox, env=env,
                                stdout=subprocess.DEVNULL, stderr=err_file)
        deadline = time.monotonic() + RUN_TIMEOUT_S + 60
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                proc.returncode = -9
                err_file.seek(0)
                return Outcome("other", None, "hung (killed)", err_file.read().decode(errors="replace"),
                               time.perf_counter() - t0, usage.ru_maxrss * 1024)
            time.sleep(0.05)
        proc.returncode = os.waitstatus_to_exitcode(status)
        err_file.seek(0)
        stderr = err_file.read().decode(errors="replace")
    outcome = judge(mutant, proc.returncode, stderr, sandbox, before)
    outcome.seconds = time.perf_counter() - t0
    outcome.max_rss = usage.ru_maxrss * 1024  # Linux reports kilobytes
    if outcome.kind != "other" and outcome.max_rss > MAX_RSS_BYTES:
        outcome = Outcome("other", proc.returncode, f"peak RSS {outcome.max_rss / 1e9:.2f} GB", stderr,
                          outcome.seconds, outcome.max_rss)
    return outcome


def campaign(seed: int, count: int, *, subprocess_samples: int = 0, targets: tuple[str, ...] = TARGETS,
             progress=None) -> dict:
    """Run mutants 0 … count−1 of ``seed`` in this process, then ``subprocess_samples`` of them again
    as separate processes (the first clean errors and the first valid proof, so the real stderr and
    exit path of each kind are seen). Returns the counts, the 'other' runs and the peak RSS.
    Call from a process of its own (it changes the working directory and TMPDIR while it runs)."""
    tally = Tally()
    kinds: dict[int, str] = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="inkproof-fuzz-") as top:
        top = Path(top)
        sandbox, scratch = top / "sandbox", top / "scratch"
        sandbox.mkdir()
        scratch.mkdir()
        saved_tmp = tempfile.tempdir
        tempfile.tempdir = str(sandbox / "tmp")  # what the run creates in TMPDIR is seen (and must go)
        os.environ["TMPDIR"] = tempfile.tempdir
        try:
            for i in range(count):
                m = mutant(seed, i, targets)
                outcome = run_in_process(m, sandbox, scratch)
                tally.add(m, outcome)
                kinds[i] = outcome.kind
                if progress:
                    progress(i + 1, count, m, outcome)
        finally:
            tempfile.tempdir = saved_tmp
        errors = [i for i, k in kinds.items() if k == "error"]
        proofs = [i for i, k in kinds.items() if k == "proof"]
        sample = (proofs[:1] + errors)[:subprocess_samples]
        sub_rss = 0
        for i in sample:
            m = mutant(seed, i, targets)
            outcome = run_subprocess(m, sandbox)
            sub_rss = max(sub_rss, outcome.max_rss)
            tally.add(m, outcome, how="subprocess")
    import resource
    # RUSAGE_CHILDREN: the largest of every child waited for — the subprocess samples and whatever
    # inkproof itself runs as a process (Ghostscript, a MuPDF worker); kilobytes on Linux.
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    return {"seed": seed, "count": count, "targets": list(targets), "tried": tally.tried,
            "clean_error": tally.clean_error, "valid_proof": tally.valid_proof, "other": tally.other,
            "others": tally.others, "subprocess_runs": len(sample),
            "in_process_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "children_peak_rss_mb": round(max(children, sub_rss) / 2**20, 1),
            "seconds": round(time.perf_counter() - t0, 1), "line": tally.line()}
