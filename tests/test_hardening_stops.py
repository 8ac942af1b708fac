"""Stops a session meets in a lab, each ending as a resumable stop or one line with its
exit status, nothing recorded lost and no run filed twice: a closed stdout (``| head``),
SIGHUP (the terminal closed), stray or FIFO journals, and a disk too full for the final
run file followed by ``recover`` and ``--resume``."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment import runfile as rf
from experiment.session import Session, SessionOptions
from hoid.exitcodes import ExitCode
from tests.test_hardening_lock_session import ENV, ROOT, _journal, _start

SMOKE = ["--protocol", "smoke", "--input", "virtual"]


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "session.json").read_text())


@pytest.mark.slow
def test_closed_stdout_stops_the_session_resumable(tmp_path):
    from experiment.__main__ import main

    d = tmp_path / "d"
    cmd = (f"{sys.executable} -m experiment session --subject S04 --data-dir {d} "
           f"{' '.join(SMOKE)} --fast | head -1")
    out = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], cwd=ROOT, env=ENV,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == ExitCode.RESUMABLE, out.stderr
    assert out.stdout.count("\n") == 1 and "Traceback" not in out.stderr
    m = _manifest(d / "S04")
    assert m["state"] == "in_progress"
    assert m["events"][-1] == {**m["events"][-1], "what": "stopped", "reason": "stdout closed"}
    assert all(r["status"] != "running" for r in m["runs"])
    assert main(["session", "--subject", "S04", "--data-dir", str(d), *SMOKE, "--fast",
                 "--quiet", "--resume"]) == ExitCode.OK
    assert _manifest(d / "S04")["state"] == "complete"


@pytest.mark.slow
def test_sighup_stops_the_session_resumable(tmp_path):
    subj = tmp_path / "S05"
    proc = _start(tmp_path, "S05")
    try:
        _journal(subj, proc)
        time.sleep(0.5)
        proc.send_signal(signal.SIGHUP)
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
        err = proc.stderr.read()
        proc.stderr.close()
    assert proc.returncode == ExitCode.RESUMABLE, err
    m = _manifest(subj)
    assert m["events"][-1]["what"] == "stopped" and m["events"][-1]["reason"] == "SIGHUP"
    rec = m["runs"][-1]
    run = rf.read_run(subj / rec["file"])
    assert run.status == "aborted" and run.meta["status_reason"] == "session stopped (SIGHUP)"
    assert not list(subj.glob(".*.journal.arrows"))


def test_stray_and_fifo_journals_do_not_stop_or_hang_recover(tmp_path, capsys):
    from experiment.__main__ import main
    from tests.test_hardening_links import _cols, _meta

    (tmp_path / "A0").mkdir()
    stray = tmp_path / "A0" / "..journal.arrows"
    stray.write_bytes(b"x")
    fifo = tmp_path / "A0" / ".A0_SI-ft_train_r001.parquet.journal.arrows"
    os.mkfifo(fifo)
    (tmp_path / "B1").mkdir()
    good = rf.journal_path(tmp_path / "B1" / rf.run_filename("B1", "SI-ft", "training", 1))
    j = rf.Journal(good, _meta(subject="B1"), batch_rows=50)
    j.append_block({c: v[:80] for c, v in _cols(200).items()})
    j.close()
    capsys.readouterr()
    t0 = time.monotonic()
    rc = main(["recover", str(tmp_path)])
    out, err = capsys.readouterr()
    assert time.monotonic() - t0 < 120  # a FIFO opened for reading would block for ever
    assert rc == ExitCode.DATA
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in err
    assert any(str(stray) in x and "not a journal of a run" in x for x in lines)
    assert any(str(fifo) in x and "not a regular file" in x for x in lines)
    assert stray.exists() and fifo.exists()  # left in place
    # the later subject's journal was recovered all the same
    assert not good.exists() and rf.read_run(rf.run_path_of_journal(good)).status == "partial"


def test_disk_full_at_the_final_write_then_recover_then_resume(tmp_path, monkeypatch, capsys):
    """The run file cannot be written (disk full) but the journal holds every sample:
    the session stops (exit 6, one line naming the journal's run once); `recover` files
    the run as complete and the manifest says so; `--resume` does not repeat it."""
    from experiment.__main__ import main
    from hoid.errors import OutputError

    from experiment.protocol_adapter import load_spec

    spec = load_spec("smoke").with_timing(run_in=0.5, measurement=2.0)
    real = rf.write_run

    def full(path, columns, meta):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(rf, "write_run", full)
    opts = SessionOptions(tmp_path, "S06", input_kind="virtual", fast=True, log=lambda s: None)
    with pytest.raises(OutputError) as exc:
        Session(spec, opts).run()
    monkeypatch.setattr(rf, "write_run", real)
    subj = tmp_path / "S06"
    first = _manifest(subj)["runs"][0]
    assert str(exc.value).count(first["file"]) == 1, str(exc.value)
    assert first["status"] == "partial" and first["phase"] == "familiarisation"
    capsys.readouterr()
    assert main(["recover", str(tmp_path)]) == ExitCode.OK
    rec = _manifest(subj)["runs"][0]
    assert rec["status"] == "complete" and rec["n_samples"] == 250
    opts = SessionOptions(tmp_path, "S06", input_kind="virtual", fast=True, resume=True,
                          stop_after_runs=1, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    m = _manifest(subj)
    assert m["runs"][0]["status"] == "complete"
    fam = [r for r in m["runs"] if r["phase"] == "familiarisation"
           and r["condition"] == first["condition"]]
    assert len(fam) == 1 and len(m["runs"]) == 2  # the recovered run counts: not repeated


@pytest.mark.slow
def test_control_process_killed_mid_run_ends_that_run_as_aborted(tmp_path):
    import psutil

    subj = tmp_path / "S03"
    proc = _start(tmp_path, "S03")
    try:
        j = _journal(subj, proc)
        time.sleep(1.0)
        kids = [c for c in psutil.Process(proc.pid).children()
                if "resource_tracker" not in " ".join(c.cmdline())]
        assert len(kids) == 1, [c.cmdline() for c in kids]
        kids[0].send_signal(signal.SIGKILL)  # the control process, mid-run
        deadline = time.time() + 120
        killed = rf.run_path_of_journal(j)
        while time.time() < deadline and not killed.exists() and proc.poll() is None:
            time.sleep(0.1)
        assert killed.exists(), proc.stderr.read() if proc.poll() is not None else "no file"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(120)
        err = proc.stderr.read()
        proc.stderr.close()
    assert proc.returncode == ExitCode.RESUMABLE, err  # the session went on until stopped
    run = rf.read_run(killed)
    assert run.status == "aborted" and "the control process ended" in run.meta["status_reason"]
    m = _manifest(subj)
    rec = next(r for r in m["runs"] if r["file"] == killed.name)
    assert rec["status"] == "aborted" and all(r["status"] != "running" for r in m["runs"])
