"""Stops a session meets in a lab, each ending as a resumable stop or one line with its
exit status, nothing recorded lost and no run filed twice: a closed stdout (``| head``),
SIGHUP (the terminal closed) and SIGTERM, stray or FIFO journals, a disk too full for the
final run file followed by ``recover`` and ``--resume``, and the subject's window
destroyed from outside (``xdotool windowclose`` on a real X server)."""

from __future__ import annotations

import errno
import json
import os
import signal
import shutil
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
@pytest.mark.parametrize("sig", ["SIGHUP", "SIGTERM"])
def test_sighup_and_sigterm_stop_the_session_resumable(tmp_path, sig):
    """SIGHUP (the terminal closed) and SIGTERM stop the session resumably; the run in
    progress is kept as aborted with the signal as its reason, not "window closed"."""
    subj = tmp_path / "S05"
    proc = _start(tmp_path, "S05")
    try:
        _journal(subj, proc)
        time.sleep(0.5)
        proc.send_signal(getattr(signal, sig))
        proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
        err = proc.stderr.read()
        proc.stderr.close()
    assert proc.returncode == ExitCode.RESUMABLE, err
    m = _manifest(subj)
    assert m["events"][-1]["what"] == "stopped" and m["events"][-1]["reason"] == sig
    rec = m["runs"][-1]
    run = rf.read_run(subj / rec["file"])
    assert run.status == "aborted" and run.meta["status_reason"] == f"session stopped ({sig})"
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


def _xdotool(env, *args) -> list[str]:
    out = subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=30)
    return out.stdout.split()


def _x_session(tmp_path: Path, env: dict) -> subprocess.Popen:
    cfg = tmp_path / "lab.toml"
    cfg.write_text("[display]\nwidth_px = 640\nheight_px = 400\nscreen_width_in = 10.45\n")
    return subprocess.Popen(
        [sys.executable, "-m", "experiment", "session", "--protocol", "smoke", "--subject", "S08",
         "--data-dir", str(tmp_path), "--input", "virtual", "--config", str(cfg),
         "--skip-preflight", "--run-in", "0.5", "--measurement", "20", "--allow-unanalysable"],
        cwd=ROOT, env={**env, "PYTHONPATH": str(ROOT)}, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _window(env, proc) -> str:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        found = _xdotool(env, "search", "--class", "manctl")
        if found:
            return found[0]
        time.sleep(0.05)
    raise AssertionError(f"no window (exit {proc.poll()})")


def _destroyed(proc) -> tuple[str, str]:
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.RESUMABLE, err
    assert "X Error" not in err and "Traceback" not in err, err
    assert out.strip().splitlines()[-1] == "session stopped (window closed); continue it with " \
                                           "--resume", out
    return out, err


@pytest.mark.slow
@pytest.mark.parametrize("when", ["instructions", "run"])
def test_window_destroyed_from_outside_stops_the_session_resumable(tmp_path, x11_env, when):
    """``xdotool windowclose`` destroys the X window under SDL: SDL's next request on it
    fails with BadWindow, which Xlib's default handler answers with exit(1).  The session
    treats it as a window close: exit 4, one line, the run in progress filed as aborted."""
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (apt-get install xdotool): the check needs it")
    subj = tmp_path / "S08"
    proc = _x_session(tmp_path, x11_env)
    win = _window(x11_env, proc)
    if when == "run":  # Enter at the instructions and at the ready gate, until the run starts
        deadline = time.monotonic() + 120
        while not list(subj.glob(".*.journal.arrows")) and time.monotonic() < deadline \
                and proc.poll() is None:
            _xdotool(x11_env, "key", "--window", win, "Return")
            time.sleep(0.3)
        assert list(subj.glob(".*.journal.arrows")), proc.poll()
        time.sleep(1.5)  # a journal block or more on disk
    else:
        time.sleep(0.5)
    _xdotool(x11_env, "windowclose", win)
    _destroyed(proc)
    m = _manifest(subj)
    assert m["state"] == "in_progress"
    assert m["events"][-1] == {**m["events"][-1], "what": "stopped", "reason": "window closed"}
    assert all(r["status"] != "running" for r in m["runs"])
    assert not list(subj.glob(".*.journal.arrows"))
    if when == "instructions":
        assert m["runs"] == []
        return
    rec = m["runs"][-1]
    run = rf.read_run(subj / rec["file"])
    assert rec["status"] == run.status == "aborted" and run.meta["status_reason"] == "window closed"
    assert rec["n_samples"] == len(run.columns["k"]) > 0


_FOREIGN_X_ERROR = """
import ctypes, pygame
from experiment.config import DisplayConfig
from experiment.display import Display
from experiment.inputs import prepare_sdl_environment
prepare_sdl_environment()
d = Display(DisplayConfig(width_px=320, height_px=200, screen_width_in=10.0))
assert d.events() is not None and d.lost_reason() is None
get = ctypes.pythonapi.PyCapsule_GetPointer
get.restype, get.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
dpy = get(pygame.display.get_wm_info()["display"], b"display")
x11 = ctypes.CDLL("libX11.so.6")
x11.XMapWindow.argtypes = [ctypes.c_void_p, ctypes.c_ulong]
x11.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
x11.XMapWindow(dpy, 0x1fffffff)  # no such window: BadWindow, X_MapWindow (request 8)
x11.XSync(dpy, 0)
print(d.lost_reason(), [e.type == pygame.QUIT for e in d.events()][-1])
d.close()
"""


def test_an_x_error_on_another_resource_is_a_stop_with_its_name(x11_env):
    """Any X error the server reports makes the window unusable for the session: it is
    recorded (name and request) and ends the session as a stop, not the process."""
    out = subprocess.run([sys.executable, "-c", _FOREIGN_X_ERROR], cwd=ROOT,
                         env={**x11_env, "PYTHONPATH": str(ROOT)}, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "X Error" not in out.stderr
    assert out.stdout.strip() == "X server error BadWindow (request 8.0) True"
