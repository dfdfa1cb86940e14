"""``inkproof batch``: proofs for many jobs, each file isolated, outputs atomic and up to date.

Work is one file per task in a pool of worker processes. ``--jobs N`` is how many cores the batch
may use (default: all), as ``make -j``: N single-threaded workers, or, when there are fewer files
than N, one worker per file with the spare cores as its kernels' threads (``threads_per_worker``),
so ``--jobs 1`` keeps to one core and a lone B1 sheet still uses every core.
A file that raises becomes an error row with its one-line reason; a file that crashes its worker
(a segfault in a backend) breaks the pool, so the pool is rebuilt and every file that was in flight
is retried alone: the one that breaks it again is the crasher and becomes an error row. The rest
carry on. A proof whose output already records the same batch key (input path, size and mtime,
render options and the files they name, ink library, inkproof version) is skipped unless
``--force``. ``--webcam INDEX`` is one frame for the whole batch, grabbed before the workers start
(``commands.batch``), not a camera opened by every worker for every page.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import glob
import hashlib
import io
import json
import multiprocessing
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from inkproof import __version__
from inkproof.errors import InkproofError, InputError

JOB_SUFFIXES = (".tif", ".tiff", ".pdf")
SUMMARY_FIELDS = ("file", "page", "status", "error", "inks", "time_s", "output")


@dataclass
class Row:
    """One line of batch.json / batch.csv."""

    file: str
    page: int | None
    status: str                  # "ok" | "skipped" | "error"
    error: str = ""
    inks: list[str] = field(default_factory=list)
    time_s: float = 0.0
    output: str = ""


def expand_inputs(inputs: list[str]) -> list[Path]:
    """Files, folders (their job files, not recursive) and globs → sorted unique job paths."""
    out: list[Path] = []
    for spec in inputs:
        if any(c in spec for c in "*?["):
            matches = sorted(glob.glob(spec))
            if not matches:
                raise InputError(f"no file matches {spec!r}")
            out.extend(Path(m) for m in matches if Path(m).is_file())
        elif Path(spec).is_dir():
            out.extend(sorted(p for p in Path(spec).iterdir()
                              if p.is_file() and p.suffix.lower() in JOB_SUFFIXES and "(" not in p.name))
        else:
            out.append(Path(spec))  # missing files become error rows, not a usage error
    seen, unique = set(), []
    for p in out:
        key = os.path.abspath(p)
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


#: Options that may name a file the proof reads besides the job: a file changed in place (a new
#: webcam frame, an edited press profile) makes every proof out of date, as the job's own file does.
FILE_OPTIONS = ("webcam", "env", "normal_map", "press", "display")


def _stamp(path: Path) -> list:
    try:
        st = path.stat()
        return [str(path.resolve()), st.st_size, st.st_mtime_ns]
    except OSError:
        return [str(path), None, None]


def batch_key(path: Path, opts: dict, library_digest: str) -> str:
    """What an output must record to count as up to date for ``path`` rendered with ``opts``: the
    job file's and every option file's (``FILE_OPTIONS``) path, size and mtime, the options, the ink
    library, the inkproof version."""
    files = {k: _stamp(Path(str(opts[k]))) for k in FILE_OPTIONS
             if opts.get(k) is not None and Path(str(opts[k])).is_file()}
    text = json.dumps([_stamp(path), opts, files, library_digest, __version__], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _output_name(path: Path, page: int | None, n_pages: int, suffix: str) -> str:
    return f"{path.stem}{'' if page is None or n_pages == 1 else f'-p{page}'}{suffix}"


def _up_to_date(target: Path, key: str) -> bool:
    from inkproof.output import read_settings
    if not target.exists():
        return False
    try:
        return read_settings(target).get("batch_key") == key
    except (InkproofError, OSError, ValueError):
        return False


def proof_file(path: str, out_dir: str, opts: dict, suffix: str, force: bool, library_digest: str) -> list[dict]:
    """Worker: every page of one job file → proofs in ``out_dir``; returns rows (as dicts)."""
    from inkproof import commands

    p = Path(path)
    t0 = time.perf_counter()
    key = batch_key(p, opts, library_digest)
    rows: list[dict] = []
    try:
        if p.suffix.lower() == ".pdf" or _is_pdf(p):
            from inkproof.io.pdf import pdf_page_count
            n = pdf_page_count(p)
            pages = list(range(1, n + 1))
        else:
            n, pages = 1, [None]
        for page in pages:
            t1 = time.perf_counter()
            target = Path(out_dir) / _output_name(p, page, n, suffix)
            if not force and _up_to_date(target, key):
                rows.append(asdict(Row(path, page, "skipped", output=str(target))))
                continue
            done = commands.proof_page(p, target, {**opts, "page": page or 1},
                                       extra={"webcam": opts["webcam"], "env_option": opts["env"],
                                              "batch_key": key, "page": page})
            rows.append(asdict(Row(path, page, "ok", inks=list(done.names),
                                   time_s=round(time.perf_counter() - t1, 3), output=str(target))))
    except InkproofError as e:
        rows.append(asdict(Row(path, None, "error", error=str(e), time_s=round(time.perf_counter() - t0, 3))))
    except MemoryError:
        rows.append(asdict(Row(path, None, "error", error=f"{path}: out of memory")))
    return rows


def _is_pdf(p: Path) -> bool:
    try:
        with p.open("rb") as f:
            return f.read(5) == b"%PDF-"
    except OSError:
        return False


def threads_per_worker(jobs: int, workers: int) -> int:
    """Kernel threads each of ``workers`` processes gets from a budget of ``jobs`` cores (≥ 1)."""
    return max(1, jobs // max(1, workers))


def run_batch(inputs: list[str], out_dir: str, opts: dict, *, jobs: int | None = None, force: bool = False,
              suffix: str = ".png", stdout=None, threads: int | None = None) -> tuple[list[Row], int]:
    """Proof every input; write ``batch.json`` and ``batch.csv`` into ``out_dir``. Returns the rows and
    the number of failed files. ``jobs``: cores to use (default: all); ``threads``: kernel threads per
    worker instead of ``threads_per_worker`` (benchmarks/jobs_throughput.py compares the two)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from inkproof.inks import InkLibrary

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = expand_inputs(inputs)
    digest = InkLibrary.load(opts["inks"] or ()).digest()
    jobs = max(1, jobs or os.cpu_count() or 1)
    rows: list[Row] = []
    console = Console(file=stdout or io.StringIO(), stderr=False)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("ETA"), TimeRemainingColumn())
    pending = [str(f) for f in files]
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task("proofing", total=len(pending))

        def record(new_rows: list[dict]):
            for r in new_rows:
                rows.append(Row(**r))
            last = new_rows[-1] if new_rows else None
            state = f"{Path(last['file']).name}: {last['status']}" if last else ""
            bar.update(task, advance=1, description=f"proofing {state}"[:60])

        suspects: list[str] = []
        while pending or suspects:
            if suspects:  # files in flight when a worker died: one at a time, alone
                batch, parallel = [suspects.pop(0)], 1
            else:
                batch, pending, parallel = pending, [], jobs
            workers = min(parallel, len(batch))
            with _pool_environment(), \
                    cf.ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=_init_worker,
                                           initargs=(threads or threads_per_worker(jobs, workers),)) as pool:
                futures = {pool.submit(proof_file, f, str(out), opts, suffix, force, digest): f for f in batch}
                broken: list[str] = []
                for fut in cf.as_completed(futures):
                    f = futures[fut]
                    try:
                        record(fut.result())
                    except cf.process.BrokenProcessPool:
                        broken.append(f)
                if broken:
                    if parallel == 1:
                        record([asdict(Row(f, None, "error", error=f"{f}: the worker process crashed on this file"))
                                for f in broken])
                    else:
                        suspects.extend(broken)
    rows.sort(key=lambda r: (r.file, r.page or 0))
    _write_summary(out, rows)
    failed = len({r.file for r in rows if r.status == "error"})
    return rows, failed


#: What the forkserver imports once for every worker: the pipeline, and the modules a proof imports
#: lazily (numba alone is 0.15 s). Importing starts no threads (numba's start at the first parallel
#: kernel), so forking after it is safe.
_PRELOAD = ("inkproof.batch", "inkproof.commands", "inkproof.render", "inkproof.io", "numba", "cv2",
            "inkproof.tracking", "inkproof.gloss.kernel", "inkproof.gloss.dfg", "inkproof.gloss.prewarm")


def _context():
    """A forkserver that has imported the pipeline once (workers start in ~0.1 s instead of ~1.5 s
    re-importing NumPy, OpenCV, colour-science and numba each); spawn where there is no forkserver.
    Not plain fork: the parent may hold OpenBLAS / numba threads."""
    try:
        ctx = multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("spawn")
    ctx.set_forkserver_preload(list(_PRELOAD))
    return ctx


class _pool_environment:
    """One thread each for OpenBLAS and OpenMP in the workers (the pipeline's BLAS calls are 3×3
    products, not worth a thread pool; two workers each starting one per core would oversubscribe
    the cores). The same values for every pool: a forkserver keeps the environment it was started
    with, so a per-pool value would reach only the first pool's workers. The parent's environment
    is restored."""

    KEYS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in self.KEYS}
        for k in self.KEYS:
            os.environ[k] = "1"
        return self

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        return False


def _init_worker(threads: int) -> None:
    """Pool initializer: this worker's numba kernels (and OpenCV's, OpenImageIO's) run on ``threads``
    threads (``threads_per_worker``), so the workers together keep to the ``--jobs`` cores and never
    oversubscribe them. The forkserver has imported numba (its thread count then is the cores, or
    NUMBA_NUM_THREADS); where it has not (spawn), NUMBA_NUM_THREADS is set before the worker first
    imports it."""
    import sys

    if "cv2" in sys.modules:
        sys.modules["cv2"].setNumThreads(threads)
    if "OpenImageIO" in sys.modules:  # its codecs' worker threads (default: one per core)
        sys.modules["OpenImageIO"].attribute("threads", threads)
    if "numba" in sys.modules:
        import numba
        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    else:
        limit = os.environ.get("NUMBA_NUM_THREADS")
        os.environ["NUMBA_NUM_THREADS"] = str(min(threads, int(limit)) if limit and limit.isdigit() else threads)


def _write_summary(out: Path, rows: list[Row]) -> None:
    from inkproof.output import atomic_write

    def write_json(tmp):
        Path(tmp).write_text(json.dumps({"inkproof": __version__, "rows": [asdict(r) for r in rows]}, indent=2))

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=SUMMARY_FIELDS)
            w.writeheader()
            for r in rows:
                d = asdict(r)
                d["inks"] = ";".join(d["inks"])
                w.writerow(d)

    atomic_write(out / "batch.json", write_json)
    atomic_write(out / "batch.csv", write_csv)
