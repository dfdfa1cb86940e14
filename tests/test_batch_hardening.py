"""``inkproof batch`` under damage, crashes and signals (issue 15: R1, R2, R3, R6), through the real
CLI in a subprocess: no job lost to another's failure, no orphan temporary file, no "ok" for a file
that was not verified, a summary however the batch ends.

Long proofs and crashing backends are made deterministic with the batch's test hook
(``batch.FAULT_ENV``: a worker stalls or kills itself right after it staged a named file's page);
every wait is on an observable event (a staged file appearing, the process exiting) with a
generous deadline, never a sleep tuned to the machine's speed."""

import csv
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from inkproof.batch import FAULT_ENV, STAGING_PREFIX

DEADLINE_S = 300  # for a whole batch of four small cards on a loaded 2-core machine: never reached


def start(*args, fault: str = "", preexec=None) -> subprocess.Popen:
    """``python -m inkproof batch ARGS`` in its own session (its own process group, as a shell
    job is), with ``FAULT_ENV`` set to ``fault``."""
    env = {**os.environ, FAULT_ENV: fault}
    return subprocess.Popen([sys.executable, "-m", "inkproof", "batch", *map(str, args)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=preexec)


def finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"batch did not end within {DEADLINE_S} s\n{out}\n{err}")
    return proc.returncode, out, err


def batch(*args, fault: str = "", preexec=None) -> tuple[int, str, str]:
    return finish(start(*args, fault=fault, preexec=preexec))


def wait_for(proc: subprocess.Popen, found, what: str):
    """Poll ``found()`` until it returns something truthy; fail if the batch ends first."""
    t_end = time.monotonic() + DEADLINE_S
    while time.monotonic() < t_end:
        hit = found()
        if hit:
            return hit
        if proc.poll() is not None:
            pytest.fail(f"batch ended (exit {proc.returncode}) before {what}: {proc.communicate()}")
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    pytest.fail(f"no {what} within {DEADLINE_S} s")


def staged(out: Path, name: str):
    """The page of ``name`` a worker has staged (written, not yet verified and moved), if any."""
    return next(out.glob(f"{STAGING_PREFIX}*/w*/{name}"), None)


def session_processes(sid: int) -> list[int]:
    """PIDs of the live processes of session ``sid`` (the batch, its forkserver and workers)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # field 6 (session), after state, ppid, pgrp
            pids.append(int(stat.parent.name))
    return pids


def parent_of(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def summary(out: Path) -> dict:
    data = json.loads((out / "batch.json").read_text())
    data["by_name"] = {Path(r["file"]).name: r for r in data["rows"]}
    return data


def pixels(path: Path) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    try:
        return inp.read_image()
    finally:
        inp.close()


def listing(folder: Path) -> list[str]:
    """Every entry of ``folder``, hidden ones (staging folders, temp files) included."""
    return sorted(p.name for p in folder.iterdir())


def no_traceback(err: str) -> None:
    assert "Traceback" not in err, err


@pytest.fixture
def cards(tmp_path, examples_dir) -> Path:
    """a.tif … d.tif: four copies of the example card (each a ~1 s proof)."""
    d = tmp_path / "jobs"
    d.mkdir()
    for name in ("a.tif", "b.tif", "c.tif", "d.tif"):
        shutil.copy(examples_dir / "card.tif", d / name)
    return d


def damage_samples_per_pixel_type(path: Path, new_type: int = 11) -> None:
    """Change the type field of the SamplesPerPixel (277) IFD entry: one byte, as the issue's
    reproduction (SHORT → FLOAT made the TIFF reader raise a TypeError)."""
    data = bytearray(path.read_bytes())
    order = "<" if data[:2] == b"II" else ">"
    ifd = struct.unpack(order + "I", data[4:8])[0]
    (count,) = struct.unpack(order + "H", data[ifd:ifd + 2])
    for i in range(count):
        entry = ifd + 2 + 12 * i
        if struct.unpack(order + "H", data[entry:entry + 2])[0] == 277:
            data[entry + 2:entry + 4] = struct.pack(order + "H", new_type)
            path.write_bytes(bytes(data))
            return
    raise AssertionError("no SamplesPerPixel tag")


# --- R3: one damaged file is one error row ----------------------------------------------------------

def test_any_exception_in_one_file_is_its_error_row_and_the_others_are_proofed(tmp_path, cards):
    """b.tif raises a TypeError in the worker (the hook: a bug in a stage), c.tif has one damaged
    type byte; a.tif and d.tif are proofed, both bad files are one-line error rows on stderr and in
    batch.json/csv, exit 1, no traceback."""
    damage_samples_per_pixel_type(cards / "c.tif")
    out = tmp_path / "out"
    code, stdout, err = batch(cards, "-o", out, "--env", "studio", "--jobs", "2", fault="b.tif=raise")
    no_traceback(err)
    assert code == 1, err
    s = summary(out)
    assert s["status"] == "complete"
    assert {n: r["status"] for n, r in s["by_name"].items()} == {"a.tif": "ok", "b.tif": "error", "c.tif": "error",
                                                              "d.tif": "ok"}
    assert "TypeError" in s["by_name"]["b.tif"]["error"] and FAULT_ENV in s["by_name"]["b.tif"]["error"]
    errors = [line for line in err.splitlines() if line.startswith("inkproof: error:")]
    assert len(errors) == 2 and all(str(cards / n) in e for n, e in zip(("b.tif", "c.tif"), errors))
    assert "2 proofed, 0 up to date, 2 failed" in stdout
    assert listing(out) == ["a.png", "batch.csv", "batch.json", "d.png"]
    with open(out / "batch.csv") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["ok", "error", "error", "ok"]


def test_an_uncreatable_output_folder_is_one_line_exit_2(tmp_path, cards):
    (tmp_path / "file").write_text("not a folder")
    for out in (tmp_path / "file" / "out", tmp_path / "file"):
        code, stdout, err = batch(cards, "-o", out, "--env", "studio")
        no_traceback(err)
        assert code == 2 and err.count("\n") == 1 and str(out) in err, err
        assert "output folder" in err and stdout == ""


@pytest.fixture
def read_only_folder(tmp_path):
    """An existing folder this process cannot write into. Root ignores permission bits, so as root
    the folder is made immutable (chattr +i) instead of chmod 0555."""
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() == 0:
        if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(d)], capture_output=True).returncode:
            pytest.skip("running as root on a file system without chattr +i: no way to make a read-only folder")
        yield d
        subprocess.run(["chattr", "-i", str(d)], check=True)
    else:
        d.chmod(0o555)
        yield d
        d.chmod(0o755)


def test_a_read_only_output_folder_fails_before_any_job(read_only_folder, cards):
    """Not every job rendered and then a failure at the summary: the folder is proved writable
    first. The stall hook on the first file would hold the batch until the deadline had any job
    started."""
    code, stdout, err = batch(cards, "-o", read_only_folder, "--env", "studio", fault="a.tif=stall")
    no_traceback(err)
    assert code == 2 and err.count("\n") == 1 and "output folder is not writable" in err, err
    assert str(read_only_folder) in err and stdout == "" and listing(read_only_folder) == []


# --- R2: an output that is an input ----------------------------------------------------------------

def test_an_output_that_is_an_input_is_refused_before_any_work(tmp_path, cards):
    """``batch DIR -o DIR --format tif`` would write a.tif's proof over a.tif: exit 2, one line,
    every input byte for byte as it was, nothing added; a symlink in another folder counts too."""
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in cards.iterdir()}
    code, stdout, err = batch(cards, "-o", cards, "--format", "tif", "--env", "studio")
    no_traceback(err)
    assert code == 2 and err.count("\n") == 1 and "would overwrite" in err, err
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in cards.iterdir()} == before
    other = tmp_path / "other"
    other.mkdir()
    (other / "c.tif").symlink_to(cards / "c.tif")
    code, _, err = batch(cards / "c.tif", "-o", other, "--format", "tif", "--env", "studio")
    assert code == 2 and str(cards / "c.tif") in err, err
    assert listing(other) == ["c.tif"] and (cards / "c.tif").read_bytes() and \
        hashlib.sha256((cards / "c.tif").read_bytes()).hexdigest() == before["c.tif"]
    code, _, err = batch(cards / "a.tif", "-o", cards, "--env", "studio", "--jobs", "1")  # a PNG beside it: fine
    assert code == 0 and (cards / "a.png").is_file(), err


# --- R6: signals and killed workers -----------------------------------------------------------------

@pytest.mark.parametrize("how, sig, status", [("Ctrl-C to the process group", signal.SIGINT, 130),
                                              ("SIGTERM to the batch", signal.SIGTERM, 143)])
def test_a_signal_stops_the_queue_and_writes_the_summary_of_what_finished(tmp_path, cards, how, sig, status):
    """One worker: a.tif is proofed, b.tif stalls after staging its page (a long proof), c.tif and
    d.tif wait. The signal ends the batch at once — the stalled worker's staged page removed, b, c
    and d "cancelled" rows, batch.json/csv written, exit 128 + N — and no process of the batch is
    left."""
    out = tmp_path / "out"
    proc = start(cards, "-o", out, "--env", "studio", "--jobs", "1", fault="b.tif=stall")
    wait_for(proc, lambda: staged(out, "b.png"), "b.tif's staged page")
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # what the terminal does on Ctrl-C: workers get it too
    else:
        os.kill(proc.pid, sig)
    code, stdout, err = finish(proc)
    no_traceback(err)
    assert code == status, (how, err)
    s = summary(out)
    assert s["status"] == "interrupted"
    assert {n: r["status"] for n, r in s["by_name"].items()} == {
        "a.tif": "ok", "b.tif": "cancelled", "c.tif": "cancelled", "d.tif": "cancelled"}
    assert s["events"][-1] == {"event": "stopped", "signal": int(sig), "signal_name": sig.name, "cancelled": 3}
    assert listing(out) == ["a.png", "batch.csv", "batch.json"]  # no temp file, no staging folder
    assert f"stopped by {sig.name}" in err and "1 proofed, 0 up to date, 0 failed, 3 cancelled" in stdout
    t_end = time.monotonic() + DEADLINE_S
    while session_processes(proc.pid) and time.monotonic() < t_end:  # the forkserver exits after the batch
        time.sleep(0.1)
    assert session_processes(proc.pid) == []


def test_a_worker_killed_once_is_retried_and_the_kill_is_recorded(tmp_path, cards):
    """kill -9 of the worker proofing b.tif (found through /proc: a grandchild of the batch, via its
    forkserver): the file is retried (the stall is on its first attempt only) and proofed, the kill is
    an event in batch.json, the killed worker's staged page is gone."""
    out = tmp_path / "out"
    proc = start(cards, "-o", out, "--env", "studio", "--jobs", "1", fault="b.tif=stall-once")
    wait_for(proc, lambda: staged(out, "b.png"), "b.tif's staged page")
    workers = [p for p in session_processes(proc.pid) if p != proc.pid and parent_of(p) != proc.pid]
    assert len(workers) == 1, workers  # --jobs 1: one worker, the child of the forkserver
    os.kill(workers[0], signal.SIGKILL)
    code, stdout, err = finish(proc)
    no_traceback(err)
    assert code == 0, err
    s = summary(out)
    assert {n: r["status"] for n, r in s["by_name"].items()} == dict.fromkeys(("a.tif", "b.tif", "c.tif", "d.tif"), "ok")
    [event] = s["events"]
    assert event["event"] == "worker died" and event["pid"] == workers[0]
    assert (event["signal"], event["signal_name"], event["action"]) == (9, "SIGKILL", "retried")
    assert Path(event["file"]).name == "b.tif"
    assert listing(out) == ["a.png", "b.png", "batch.csv", "batch.json", "c.png", "d.png"]


def test_a_file_that_kills_its_worker_twice_is_a_failed_row(tmp_path, cards):
    """b.tif's worker dies of SIGKILL on every attempt (the hook, after staging): b is an error row
    saying so, both deaths are events (retried, then failed), the others are proofed, no orphan
    temp file."""
    out = tmp_path / "out"
    code, stdout, err = batch(cards, "-o", out, "--env", "studio", "--jobs", "2", fault="b.tif=kill")
    no_traceback(err)
    assert code == 1, err
    s = summary(out)
    assert {n: r["status"] for n, r in s["by_name"].items()} == {"a.tif": "ok", "b.tif": "error", "c.tif": "ok",
                                                              "d.tif": "ok"}
    assert "worker killed by signal 9 (SIGKILL)" in s["by_name"]["b.tif"]["error"]
    assert f"inkproof: error: {cards / 'b.tif'}: worker killed by signal 9" in err
    assert [(e["signal"], e["action"], Path(e["file"]).name) for e in s["events"]] == [
        (9, "retried", "b.tif"), (9, "failed", "b.tif")]
    assert listing(out) == ["a.png", "batch.csv", "batch.json", "c.png", "d.png"]


# --- R1: only a verified write is "ok", only a complete output is up to date -------------------------

def test_a_write_cut_short_is_an_error_row_not_ok(tmp_path, cards):
    """A file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored: writes past it fail with EFBIG as on a full
    disk) below the proof's size and above the summaries': the row is an error, no proof and no
    temp file is left, exit 1."""
    import resource

    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(cards / "a.tif", one / "a.tif")
    out = tmp_path / "out"

    def small_disk():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))  # the card's PNG is ~74 kB

    code, stdout, err = batch(one, "-o", out, "--env", "studio", "--jobs", "1", preexec=small_disk)
    no_traceback(err)
    assert code == 1, err
    row = summary(out)["by_name"]["a.tif"]
    assert row["status"] == "error" and str(one / "a.tif") in row["error"] and row["sha256"] == ""
    assert listing(out) == ["batch.csv", "batch.json"]


@pytest.mark.parametrize("damage, fmt", [("truncated", "png"), ("empty", "png"), ("truncated", "tif")])
def test_a_truncated_or_empty_output_is_never_up_to_date(tmp_path, cards, damage, fmt):
    """A proof cut to 60 % (its header and settings still readable) or to 0 bytes is re-proofed,
    with or without the batch.json that recorded its size and hash (without: it must decode);
    an intact one is up to date."""
    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(cards / "a.tif", one / "a.tif")
    out, proof = tmp_path / "out", tmp_path / "out" / f"a.{fmt}"
    args = (one, "-o", out, "--env", "studio", "--jobs", "1", "--format", fmt)
    assert batch(*args)[0] == 0
    good = proof.read_bytes()
    good_pixels = pixels(proof)
    for keep_summary in (True, False):
        proof.write_bytes(good[: int(len(good) * 0.6)] if damage == "truncated" else b"")
        if not keep_summary:
            (out / "batch.json").unlink()
        code, stdout, err = batch(*args)
        assert code == 0 and "1 proofed, 0 up to date" in stdout, (keep_summary, stdout, err)
        assert np.array_equal(pixels(proof), good_pixels)  # (a TIFF's DateTime tag differs)
    code, stdout, _ = batch(*args)
    assert code == 0 and "0 proofed, 1 up to date" in stdout
    (out / "batch.json").unlink()  # no record: the intact file decodes, so it is up to date
    code, stdout, _ = batch(*args)
    assert code == 0 and "0 proofed, 1 up to date" in stdout


# --- a bug in batch itself ---------------------------------------------------------------------------

def test_a_bug_in_the_batch_itself_exits_70_with_the_summary_so_far(tmp_path, cards, monkeypatch):
    """In-process (the bug is planted in the parent's scheduler by monkeypatch): after a.tif is
    proofed, handing out the next file raises. Exit 70, one line naming the bug, batch.json with
    a.tif ok and the rest cancelled, no staging folder left."""
    import io

    from inkproof import batch as batch_module
    from inkproof.cli import main

    real_feed, calls = batch_module._Scheduler._feed, []

    def buggy_feed(self, *a, **k):
        calls.append(1)
        if len(calls) > 1:
            raise TypeError("planted bug")
        return real_feed(self, *a, **k)

    monkeypatch.setattr(batch_module._Scheduler, "_feed", buggy_feed)
    out = tmp_path / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    code = main(["batch", str(cards), "-o", str(out), "--env", "studio", "--jobs", "1"], stdout=stdout, stderr=stderr)
    assert code == 70, stderr.getvalue()
    assert stderr.getvalue().count("\n") == 1 and "internal error in inkproof batch (TypeError: planted bug" in \
        stderr.getvalue()
    s = summary(out)
    assert s["status"] == "internal error"
    assert {n: r["status"] for n, r in s["by_name"].items()} == {
        "a.tif": "ok", "b.tif": "cancelled", "c.tif": "cancelled", "d.tif": "cancelled"}
    assert listing(out) == ["a.png", "batch.csv", "batch.json"]
