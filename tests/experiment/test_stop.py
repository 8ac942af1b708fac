"""Window close and SIGTERM stop a real session on every screen, resumably, and never
decide anything: real sessions in their own process on a real X server (Xvfb), real SDL
quit events and real signals; the ready gate holds the next run until the key."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("screen_driver.py")
SCREENS = ["instructions", "ready", "countdown", "run", "score", "decision", "break",
           "reconnect", "calibration-rest", "calibration-sweep"]


def _driver(mode, targets, data, env):
    return subprocess.Popen([sys.executable, str(DRIVER), mode, ",".join(targets), str(data)],
                            cwd=ROOT, env={**env, "PYTHONPATH": str(ROOT)}, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _results(proc, on_line=None, timeout=120):
    out = []
    try:
        for line in proc.stdout:
            if on_line is not None:
                on_line(line.strip())
            if line.startswith("RESULT "):
                out.append(json.loads(line[7:]))
        proc.wait(timeout)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == 0, err
    return out


def _check_stopped(r, reason):
    m = r["manifest"]
    t = r["target"]
    assert r["code"] == ExitCode.RESUMABLE, (t, r["code"])
    assert m["state"] == "in_progress" and m["events"][-1]["what"] == "stopped", t
    assert m["events"][-1]["reason"] == reason, (t, m["events"][-1])
    assert t in r["seen"], (t, r["seen"])
    # nothing decided, nothing re-filed (before the break: the researcher's A at the
    # decision, pressed by the driver); no run left "running"
    done = [st for st in m["conditions"].values() if st["done"]]
    if t == "break":
        assert [st["decision"] for st in done] == ["researcher accepted (A)"]
        assert sum("_meas_" in f for f in r["files"]) == 2
        assert m["breaks"] == []  # the break was not taken
    else:
        assert not done and not any("_meas_" in f for f in r["files"]), (t, r["files"])
    assert all(run["status"] != "running" for run in m["runs"]), t
    assert sorted(run["file"] for run in m["runs"]) == r["files"], t
    if t == "run":  # the run in progress is kept, as aborted
        assert m["runs"][-1]["status"] == "aborted" and m["runs"][-1]["n_samples"] > 0
    if t == "decision":
        # fam + the 2 training runs of the rule's window (one more when a run was repeated)
        statuses = [run["status"] for run in m["runs"]]
        assert len(statuses) >= 3 and statuses.count("complete") >= 3, statuses
    if t == "reconnect":
        assert m["runs"][-1]["status"] == "invalid"
        assert m["calibration"]["method"] == "file"  # --calibration: no calibration screens
    if t.startswith("calibration"):
        assert "calibration" not in m  # nothing measured, nothing recorded as measured


@pytest.mark.slow
def test_window_close_stops_every_screen(tmp_path, x11_env):
    results = _results(_driver("quit", SCREENS + ["gate"], tmp_path, x11_env))
    assert [r["target"] for r in results] == SCREENS + ["gate"]
    for r in results[:-1]:
        _check_stopped(r, "window closed")
    g = results[-1]
    assert g["code"] == ExitCode.RESUMABLE  # stop_after_runs = 1
    times, t0 = g["times"], g["t0"]
    ready, key, shown = times["ready_shown"], times["key_posted"], times["countdown_shown"]
    # the run does not start before the key: the countdown appears only after it, and the
    # run's t0 follows the 1 s countdown and the run's 0.25 s start lead.  Only the order
    # of these events and the waits' lower bounds are asserted (a loaded machine makes
    # every step later, never earlier).
    assert key - ready >= 0.6
    assert key <= shown, (key, shown)
    assert t0 - shown >= 1.25 - 0.02, (t0 - shown)  # 20 ms: two wall-clock reads


@pytest.mark.slow
def test_sigterm_stops_every_screen(tmp_path, x11_env):
    proc = _driver("sigterm", SCREENS, tmp_path, x11_env)

    def on_line(line):
        if line.startswith("AT "):
            proc.send_signal(signal.SIGTERM)

    results = _results(proc, on_line)
    assert [r["target"] for r in results] == SCREENS
    for r in results:
        _check_stopped(r, "SIGTERM")


@pytest.mark.slow
def test_sigterm_to_the_command_line_session(tmp_path, x11_env):
    """`python -m experiment session` at the ready gate: SIGTERM -> exit 4, resumable."""
    cfg = tmp_path / "lab.toml"
    cfg.write_text("[display]\nwidth_px = 960\nheight_px = 540\nscreen_width_in = 10.45\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiment", "session", "--protocol", "smoke", "--subject", "S01",
         "--data-dir", str(tmp_path), "--input", "keyboard", "--config", str(cfg)],
        cwd=ROOT, env={**x11_env, "PYTHONPATH": str(ROOT)}, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        # the instructions screen waits for Enter: SIGTERM there
        import time

        deadline = time.monotonic() + 30
        man = tmp_path / "S01" / "session.json"
        while not man.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.RESUMABLE, err
    assert "session stopped (SIGTERM); continue it with --resume" in out
    m = json.loads(man.read_text())
    assert m["state"] == "in_progress" and m["events"][-1]["reason"] == "SIGTERM"
    assert m["plan"]["display_physical"] and not m["runs"]
    assert "warning" not in err  # a lab config was given
