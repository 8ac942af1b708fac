"""One writer per subject folder: the session lock (experiment.runfile.lock).

The lock is the operating system's (``flock``), so a holder that dies, however it dies,
releases it; its record (pid, host, command, start time) names the holder to whoever is
refused and tells a stale lock from a live one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment.runfile.lock import LOCK_NAME, SubjectBusyError, SubjectLock, lock_holder
from hoid.errors import exit_status
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
HOLD = ("import sys, time\n"
        "from experiment.runfile.lock import SubjectLock\n"
        "lock = SubjectLock(sys.argv[1], command='experiment session').acquire()\n"
        "print('held', flush=True)\n"
        "time.sleep(600)\n")


def _holder(folder: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.stdout.readline().strip() == "held"
    return p


def test_second_lock_is_refused_naming_the_holder(tmp_path):
    folder = tmp_path / "S01"
    with SubjectLock(folder, command="experiment session") as first:
        assert first.held and first.stale is None
        rec = json.loads((folder / LOCK_NAME).read_text())
        assert rec["pid"] == os.getpid() and rec["command"] == "experiment session"
        with pytest.raises(SubjectBusyError) as err:
            SubjectLock(folder, command="experiment recover").acquire()
        line = str(err.value)
        assert "\n" not in line and f"pid {os.getpid()} on host" in line
        assert "experiment session" in line and str(folder) in line
        assert exit_status(err.value) == ExitCode.IO
        assert lock_holder(folder)["pid"] == os.getpid()
    # released: the record is emptied, the next one takes it without a stale report
    assert (folder / LOCK_NAME).read_text() == "" and lock_holder(folder) is None
    with SubjectLock(folder) as again:
        assert again.stale is None


def test_lock_of_another_process_and_takeover_after_it_is_killed(tmp_path):
    folder = tmp_path / "S01"
    p = _holder(folder)
    try:
        with pytest.raises(SubjectBusyError, match=f"pid {p.pid} on host"):
            SubjectLock(folder).acquire()
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(30)
        p.stdout.close()
    # the holder died without releasing: the OS released the lock; its record is stale
    lock = SubjectLock(folder, command="experiment recover").acquire()
    try:
        assert lock.stale is not None and lock.stale["pid"] == p.pid
        assert f"left by pid {p.pid}" in lock.stale_line()
        assert json.loads((folder / LOCK_NAME).read_text())["pid"] == os.getpid()
    finally:
        lock.release()


def test_a_pid_that_is_alive_again_does_not_fake_a_holder(tmp_path):
    # a stale record naming a running process (pid reuse: here our own parent) does not
    # keep the folder locked: only the OS lock counts
    folder = tmp_path / "S01"
    folder.mkdir()
    (folder / LOCK_NAME).write_text(json.dumps({"pid": os.getppid(), "host": "x",
                                                "command": "experiment session"}))
    with SubjectLock(folder) as lock:
        assert lock.stale["pid"] == os.getppid()


def test_lock_file_that_is_a_link_or_fifo_is_refused(tmp_path):
    from hoid.errors import DataError

    folder = tmp_path / "S01"
    folder.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("keep")
    (folder / LOCK_NAME).symlink_to(victim)
    with pytest.raises(DataError, match="symbolic link"):
        SubjectLock(folder).acquire()
    assert victim.read_text() == "keep"
    (folder / LOCK_NAME).unlink()
    os.mkfifo(folder / LOCK_NAME)
    t0 = time.monotonic()
    with pytest.raises(DataError, match="not a regular file"):
        SubjectLock(folder).acquire()
    assert time.monotonic() - t0 < 10


def test_lock_holder_only_looks(tmp_path):
    # the probe of `analysis import --dry-run`: it creates no folder or lock file and
    # leaves a stale record as it is
    folder = tmp_path / "S01"
    assert lock_holder(folder) is None and not folder.exists()
    folder.mkdir()
    assert lock_holder(folder) is None and list(folder.iterdir()) == []
    stale = json.dumps({"pid": 1, "host": "x", "command": "experiment session"})
    (folder / LOCK_NAME).write_text(stale)
    before = os.stat(folder / LOCK_NAME)
    assert lock_holder(folder) is None
    after = os.stat(folder / LOCK_NAME)
    assert (folder / LOCK_NAME).read_text() == stale and after.st_mtime_ns == before.st_mtime_ns
    p = _holder(folder)
    try:
        assert lock_holder(folder)["pid"] == p.pid
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(30)
        p.stdout.close()


def test_a_holder_that_wrote_no_record_is_refused_after_a_short_wait(tmp_path):
    # a lock held with an empty record (a holder between its flock and its record, or
    # a probe) is retried for about 0.1 s, then refused without naming a pid
    folder = tmp_path / "S01"
    folder.mkdir()
    (folder / LOCK_NAME).write_text("")
    hold = ("import fcntl, sys\n"
            "f = open(sys.argv[1], 'rb')\n"
            "fcntl.flock(f, fcntl.LOCK_EX)\n"
            "print('held', flush=True)\n"
            "sys.stdin.read()\n")
    p = subprocess.Popen([sys.executable, "-c", hold, str(folder / LOCK_NAME)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        t0 = time.monotonic()
        with pytest.raises(SubjectBusyError, match="in use by another process") as err:
            SubjectLock(folder).acquire()
        waited = time.monotonic() - t0
        assert err.value.holder == {}
        assert 0.09 <= waited < 5, waited   # five 20 ms retries; the upper bound is slack
    finally:
        p.stdin.close()
        p.wait(30)
        p.stdout.close()
    with SubjectLock(folder) as lock:
        assert lock.stale is None
