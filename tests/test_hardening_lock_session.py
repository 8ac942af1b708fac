"""One writer per subject, through the commands as typed: a running session keeps
`recover`, a second `--resume` and a second new session out of its folder, each refused
in one line naming the holder (exit status 6), and the live run is not touched."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment import runfile as rf
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(ROOT),
       "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
# short runs that still last long enough for a second command to start beside them
TIMING = ["--run-in", "0.5", "--measurement", "20", "--allow-unanalysable"]


def _session(data: Path, subject: str, *extra: str) -> list[str]:
    return ["session", "--protocol", "smoke", "--subject", subject, "--data-dir", str(data),
            "--input", "virtual", "--headless", "--quiet", *TIMING, *extra]


def _start(data: Path, subject: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "experiment", *_session(data, subject, *extra)],
                            cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def _journal(folder: Path, proc: subprocess.Popen, old: set[Path] = frozenset()) -> Path:
    """The journal of the run ``proc`` is recording (a new one, not in ``old``)."""
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        new = [j for j in folder.glob(".*.journal.arrows") if j not in old] \
            if folder.exists() else []
        if new:
            return new[0]
        time.sleep(0.1)
    raise AssertionError(f"no journal (exit {proc.poll()}): {proc.stderr.read() if proc.poll() is not None else ''}")


def _stop(proc: subprocess.Popen) -> tuple[int, str]:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    proc.stderr.close()
    return proc.returncode, err


def _main(capsys, argv: list[str]) -> tuple[int, str]:
    from experiment.__main__ import main

    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


def _refused(rc: int, err: str, holder: subprocess.Popen, folder: Path) -> None:
    lines = [x for x in err.splitlines() if x.strip()]
    assert rc == ExitCode.IO, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"in use by pid {holder.pid} on host" in lines[0] and str(folder) in lines[0]


@pytest.mark.slow
def test_recover_leaves_a_folder_in_use_alone(tmp_path, capsys):
    subj = tmp_path / "S07"
    proc = _start(tmp_path, "S07")
    try:
        j = _journal(subj, proc)
        size = j.stat().st_size
        rc, err = _main(capsys, ["recover", str(tmp_path)])
        _refused(rc, err, proc, subj)
        # the live journal is still the session's: not turned into a partial run file
        assert j.exists() and not rf.run_path_of_journal(j).exists()
        time.sleep(1.5)
        assert j.stat().st_size > size  # and the session goes on writing it
    finally:
        rc, err = _stop(proc)
    assert rc == ExitCode.RESUMABLE, err
    m = json.loads((subj / "session.json").read_text())
    assert m["state"] == "in_progress" and m["events"][-1]["what"] == "stopped"
    assert m["events"][-1].get("reason") == "SIGTERM"
    assert not list(subj.glob(".*.journal.arrows"))  # the run ended cleanly
    run = rf.read_run(subj / m["runs"][-1]["file"])
    assert run.status in ("aborted", "partial") and "SIGTERM" in (run.meta["status_reason"] or "")


@pytest.mark.slow
def test_second_session_and_second_resume_are_refused(tmp_path, capsys):
    subj = tmp_path / "S08"
    first = _start(tmp_path, "S08")
    try:
        j1 = _journal(subj, first)
        before = (subj / "session.json").read_bytes()
        rc, err = _main(capsys, _session(tmp_path, "S08"))
        _refused(rc, err, first, subj)
        rc, err = _main(capsys, _session(tmp_path, "S08", "--resume"))
        _refused(rc, err, first, subj)
        assert (subj / "session.json").read_bytes() == before  # nothing written by them
    finally:
        rc, err = _stop(first)
    assert rc == ExitCode.RESUMABLE, err
    # a resume holds the lock too: a second resume beside it is refused
    resumed = _start(tmp_path, "S08", "--resume")
    try:
        _journal(subj, resumed, {j1})
        rc, err = _main(capsys, _session(tmp_path, "S08", "--resume"))
        _refused(rc, err, resumed, subj)
    finally:
        rc, err = _stop(resumed)
    assert rc == ExitCode.RESUMABLE, err
    m = json.loads((subj / "session.json").read_text())
    assert [e["what"] for e in m["events"]].count("resumed") == 1
    # every run the manifest lists has its file, settled
    assert all((subj / r["file"]).is_file() and r["status"] != "running" for r in m["runs"])


@pytest.mark.slow
def test_two_new_sessions_at_once_one_runs(tmp_path):
    subj = tmp_path / "S09"
    procs = [_start(tmp_path, "S09"), _start(tmp_path, "S09")]
    try:
        deadline = time.time() + 180
        while time.time() < deadline and all(p.poll() is None for p in procs):
            time.sleep(0.1)
        loser = next(p for p in procs if p.poll() is not None)
        winner = next(p for p in procs if p is not loser)
        err = loser.stderr.read()
        lines = [x for x in err.splitlines() if x.strip()]
        assert loser.returncode == ExitCode.IO and len(lines) == 1, err
        assert f"in use by pid {winner.pid}" in lines[0]
        _journal(subj, winner)
    finally:
        for p in procs:
            if p.poll() is None:
                rc, err = _stop(p)
                assert rc == ExitCode.RESUMABLE, err
            if not p.stderr.closed:
                p.stderr.close()
    m = json.loads((subj / "session.json").read_text())
    assert [e["what"] for e in m["events"]].count("created") == 1
