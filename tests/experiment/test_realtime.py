"""The control loop in its own process: real-display timing under Xvfb, stalls in the
drawing that cost no control step, frames of the latest state, window close and SIGTERM
during a run, the same samples from every loop."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.config import DisplayConfig
from experiment.display import Display, Renderer
from experiment.inputs import VirtualInput, prepare_sdl_environment
from experiment.replay import replay_run
from experiment.runloop import RunRequest, execute_run
from experiment.timing import realtime_priority
from experiment.virtual import OperatorFactory

import pygame  # a hard dependency: a broken SDL install must fail, not skip
ROOT = Path(__file__).resolve().parents[2]


def _fifo_granted() -> bool:
    with realtime_priority(True) as g:
        return g == "fifo"


def _bench(env, *args, timeout=120):
    out = subprocess.run([sys.executable, "-m", "experiment", "bench", "--json", "--skip-session",
                          "--skip-baseline", "--video", "x11", "--size", "1920x1080", *args], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=timeout)
    # 0 READY, 8 NOT READY (the timing target not met), nothing else
    assert out.returncode in (ExitCode.OK, ExitCode.TIMING), out.stderr
    res = json.loads(out.stdout)
    assert res["ready"] is (out.returncode == ExitCode.OK)
    assert res["verdict"] == "READY" if res["ready"] else res["verdict"].startswith("NOT READY: ")
    return res


@pytest.mark.slow
def test_x11_window_control_process_steps_and_draws(x11_env):
    # 2 s of the 1920x1080 window at normal priority: every step recorded, frames drawn on
    # the real X server and timed.  How well the steps keep their slots is machine-dependent
    # and measured by the benchmark below, not asserted here.
    env = {**x11_env, "PYTHONPATH": str(ROOT)}
    res = _bench(env, "--duration", "2", "--priority", "normal")
    assert res["video"] == "x11" and res["size"] == [1920, 1080] and res["loop"] == "process"
    assert res["steps"] == 200 and res["priority"] == "normal"
    assert res["frames"] > 0 and res["frame_ms_p50"] > 0 and res["frame_interval_ms_p99"] > 0
    assert 0 <= res["missed_steps"] < res["steps"]


@pytest.mark.bench
def test_x11_window_control_process_keeps_its_slots_where_one_thread_loses_them(x11_env):
    # A benchmark (docs/benchmarks.md, "Real-time control loop on a real display"): 4 s of
    # the 1920x1080 window at normal priority, the control process and the single-thread
    # loop in the same call.  On the idle 2-core VM the process loop missed no step (p99
    # 3.8 ms) and the single-thread loop 2 % (p99 12 ms); a faster idle machine keeps both
    # loops within the bound, a loaded one neither, so only the process loop is held to it.
    env = {**x11_env, "PYTHONPATH": str(ROOT)}
    res = _bench(env, "--duration", "4", "--priority", "normal",
                 "--loop", "process,single-thread")
    proc, single = res["by_loop"]["process"], res["by_loop"]["single-thread"]
    assert proc["steps"] == single["steps"] == 400
    assert proc["lateness_p99_ms"] < 8.0 and proc["missed_steps"] <= 0.02 * 400, proc
    assert proc["missed_steps"] <= single["missed_steps"], (proc, single)
    assert proc["frames_per_s"] >= 30, proc


@pytest.mark.bench
def test_x11_fullscreen_with_fifo_has_sub_millisecond_lateness(x11_env):
    if not _fifo_granted():
        pytest.skip("SCHED_FIFO is not granted to this user (rtprio); the normal-priority "
                    "test covers the control process")
    env = {**x11_env, "PYTHONPATH": str(ROOT)}
    res = _bench(env, "--duration", "4", "--priority", "fifo", "--fullscreen")
    assert res["priority"] == "fifo" and res["fullscreen"] and res["size"] == [1920, 1080]
    # the target of the experiment (p99 < 1 ms); one stall of the shared VM's hypervisor
    # may still cost a slot or two (seen once in ten runs), hence <= 2 and not 0
    assert res["lateness_p99_ms"] < 1.0, res
    assert res["missed_steps"] <= 2, res
    assert res["frames_per_s"] >= 10, res  # regression tripwire


def _run(tmp_path, smoke_spec, *, loop, seconds=3.0, on_frame=None, on_step=None,
         priority="fifo", name="S_SI-td_train_r001.parquet"):
    prepare_sdl_environment(headless=True)
    spec = smoke_spec.with_timing(run_in=0.5, measurement=seconds - 0.5)
    cond = spec.conditions[0]
    disp = Display(DisplayConfig(width_px=640, height_px=400, refresh_hz=60.0))
    try:
        req = RunRequest(cond, "training", 1, 1, 1, tmp_path / name, {"subject": "S"}, seed=3)
        out = execute_run(spec, req, VirtualInput(OperatorFactory()), display=disp,
                          priority=priority, on_frame=on_frame, on_step=on_step, loop=loop)
    finally:
        disp.close()
    return out


def _stall(i):
    if i in (10, 40):
        time.sleep(0.25)  # a window-surface update that hangs for 250 ms


def _stall_windows(run) -> list[tuple[float, float]]:
    """(start, end) in s since t0 of each 250 ms hang after a stalled frame."""
    fr = run.meta["frames"]
    t, ms = np.asarray(fr["t"]), np.asarray(fr["ms"])
    return [(t[i] + ms[i] / 1e3, t[i + 1]) for i in (10, 40)]


def _steps_inside(run, windows) -> list[int]:
    """How many steps started inside each window (steps late by a whole window start
    after it: a loop that waits for the window runs none inside)."""
    tw = np.asarray(run["t_wall"])
    return [int(np.count_nonzero((tw > a + 0.02) & (tw < b - 0.02))) for a, b in windows]


@pytest.mark.slow
def test_stalls_in_the_drawing_cost_no_control_step(tmp_path, smoke_spec):
    out = _run(tmp_path, smoke_spec, loop="process", on_frame=_stall)
    run = rf.read_run(out.path)
    frames = run.meta["frames"]
    wins = _stall_windows(run)
    assert all(b - a >= 0.25 for a, b in wins), wins  # the stalls happened
    assert max(frames["ms"]) < 250  # ... after the frames, not inside their drawing
    assert out.status in ("complete", "timing") and out.n_samples == 300
    assert replay_run(out.path).ok
    # the same stalls in the single-thread loop, in the same test: the thread that draws
    # also steps, so no step starts while the window hangs
    base = _run(tmp_path, smoke_spec, loop="single-thread", on_frame=_stall,
                name="S_SI-td_train_r002.parquet")
    brun = rf.read_run(base.path)
    assert _steps_inside(brun, _stall_windows(brun)) == [0, 0]
    assert base.timing["missed_steps"] >= 2 * 20 and base.status == "timing"
    # the control process kept stepping while the window hung: of the ~21 slots inside
    # each window at least half ran there (all of them on an idle machine or with FIFO;
    # a loaded machine at normal priority may take some slots, never the whole window)
    slots = [int((b - a - 0.04) * run.fs) for a, b in wins]
    inside = _steps_inside(run, wins)
    assert all(n >= s // 2 for n, s in zip(inside, slots)), (inside, slots)


_ONE_RUN = """
import sys
from pathlib import Path
from experiment.config import DisplayConfig
from experiment.display import Display, Renderer
from experiment.inputs import VirtualInput, prepare_sdl_environment
from experiment.protocol_adapter import load_spec
from experiment.runloop import RunRequest, execute_run
from experiment.virtual import OperatorFactory
prepare_sdl_environment()
spec = load_spec("smoke").with_timing(run_in=0.5, measurement=10.0)
disp = Display(DisplayConfig(width_px=1920, height_px=1080, screen_width_in=20.9))
req = RunRequest(spec.conditions[0], "training", 1, 1, 1, Path(sys.argv[1]), {"subject": "S"})
out = execute_run(spec, req, VirtualInput(OperatorFactory()), display=disp)
print(out.status, out.reason, flush=True)
"""


@pytest.mark.slow
def test_sigterm_during_a_run_on_x11_keeps_it_as_aborted(tmp_path, x11_env):
    env = {**x11_env, "PYTHONPATH": str(ROOT)}
    path = tmp_path / "S_SI-td_train_r001.parquet"
    proc = subprocess.Popen([sys.executable, "-c", _ONE_RUN, str(path)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        meta = None
        while meta is None and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
            if rf.journal_path(path).exists():
                _, meta = rf.read_journal(rf.journal_path(path))
        assert meta, proc.stderr.read() if proc.poll() is not None else "no journal"
        time.sleep(max(0.0, meta["timing"]["t0_unix"] + 2.0 - time.time()))
        proc.send_signal(signal.SIGTERM)  # SDL turns it into a window-close event
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    assert stdout.strip() == "aborted window closed"
    run = rf.read_run(path)
    assert run.status == "aborted" and run.meta["status_reason"] == "window closed"
    assert 150 <= len(run) < 1050 and replay_run(path).ok
    assert run.meta["display"]["driver"] == "x11" and run.meta["timing"]["loop"] == "process"
    # the window asked for vsync (lab config default); Xvfb takes the request
    assert run.meta["display"]["vsync"] == "requested"
    assert not rf.journal_path(path).exists()


@pytest.mark.slow
def test_every_loop_records_the_same_samples(tmp_path, smoke_spec):
    # the virtual operator's output depends only on its seed and the forcing, not on when
    # a step ran, so the three loops must record identical samples, bit for bit
    spec = smoke_spec.with_timing(run_in=0.2, measurement=0.8)
    cols = {}
    for i, loop in enumerate(("process", "thread", "single-thread")):
        req = RunRequest(spec.conditions[1], "training", 1, 1, 1,
                         tmp_path / f"S_DI-t_train_r{i + 1:03d}.parquet", {"subject": "S"}, seed=9)
        out = execute_run(spec, req, VirtualInput(OperatorFactory()), priority="normal",
                          loop=loop)
        assert out.status in ("complete", "timing") and out.n_samples == 100
        run = rf.read_run(out.path)
        assert run.meta["timing"]["loop"] == loop and replay_run(out.path).ok
        cols[loop] = run
    for loop in ("thread", "single-thread"):
        for c in ("u", "x", "e", "raw", "f_t", "f_d"):
            np.testing.assert_array_equal(cols[loop][c], cols["process"][c])


def test_frames_show_the_latest_step_and_window_close_aborts(tmp_path, smoke_spec):
    from experiment.display import COLOURS

    seen = {}

    def look(i):  # the picture just shown: where is the plant marker?
        a = pygame.surfarray.array3d(pygame.display.get_surface())
        px = np.argwhere(np.all(a == np.asarray(COLOURS["marker"]), axis=-1))
        seen[i] = px.mean(axis=0)
        if i == 40:  # a real SDL quit event in the window's queue, as a window manager sends
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    out = _run(tmp_path, smoke_spec, loop="process", on_frame=look, seconds=4.0)
    assert out.status == "aborted" and out.reason == "window closed"
    run = rf.read_run(out.path)
    assert run.status == "aborted" and 0 < len(run) < 400 and replay_run(out.path).ok
    assert not rf.journal_path(out.path).exists()
    fr = run.meta["frames"]
    k = np.asarray(fr["k"])
    assert len(seen) == len(k) == out.timing["frames"] >= 41
    assert np.all(np.diff(k) >= 0)
    # the marker of frame i sits at x[k_i] (display inch -> px, drawn at the integer
    # pixel; a rasterised disc's centroid is within 1 px of its centre)
    r = Renderer((640, 400), px_per_inch=640 / 20.0)
    for i, (cx, cy) in seen.items():
        ex, ey = r.to_px(run["x"][k[i]])
        assert abs(cx - int(ex)) <= 1.0 and abs(cy - int(ey)) <= 1.0, (i, cx, ex)
    # ... and k_i is the step finished last when the frame started: measured against the
    # steps' own start times in the same run (the last step started before the frame is
    # at most one ahead of the one shown: it may still be running), so a control process
    # that is late on a loaded machine does not count against the frames
    latest = np.searchsorted(np.asarray(run["t_wall"]), np.asarray(fr["t"]), side="right") - 1
    assert np.median(latest - k) <= 1, latest - k


def test_esc_confirmation_goes_to_the_researcher_console_not_the_subject(tmp_path, smoke_spec):
    # Esc at ~0.5 s, N at ~1.0 s: the question is handed to ``confirm`` (the researcher's
    # terminal) when it is asked and when it is answered, and the run goes on to the end;
    # nothing is drawn over the tracking display (no overlay text on the frames).
    prepare_sdl_environment(headless=True)
    spec = smoke_spec.with_timing(run_in=0.5, measurement=1.5)
    disp = Display(DisplayConfig(width_px=640, height_px=400, refresh_hz=60.0))
    calls: list[bool] = []
    t_start: list[float] = []
    sent = {"esc": False, "n": False}

    def poll():
        evs = pygame.event.get()
        if not t_start:
            t_start.append(time.monotonic())
        dt = time.monotonic() - t_start[0]
        if dt > 1.5 and not sent["esc"]:   # the control process takes ~1 s to start
            sent["esc"] = True
            evs.append(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode=""))
        elif dt > 2.0 and sent["esc"] and not sent["n"] and calls == [True]:
            sent["n"] = True
            evs.append(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_n, mod=0, unicode="n"))
        return evs

    overlays = []
    real_overlay = __import__("experiment.realtime", fromlist=["overlay"]).overlay
    import experiment.realtime as rt

    rt.overlay = lambda *a: overlays.append(a)  # any call would draw on the subject's screen
    try:
        req = RunRequest(spec.conditions[0], "training", 1, 1, 1, tmp_path / "S_SI-td_train_r001.parquet",
                         {"subject": "S"}, seed=3)
        out = execute_run(spec, req, VirtualInput(OperatorFactory()), display=disp,
                          priority="normal", poll_events=poll, confirm=calls.append)
    finally:
        rt.overlay = real_overlay
        disp.close()
    assert sent == {"esc": True, "n": True}
    assert calls == [True, False]
    assert not overlays
    assert out.status in ("complete", "timing") and out.n_samples == 200


def test_priority_without_sched_fifo_uses_the_process_priority(monkeypatch):
    # macOS and Windows have no os.sched_setscheduler: the process priority is raised
    # instead (nice -10 here, as root; HIGH_PRIORITY_CLASS on Windows) and restored
    import os

    import psutil

    monkeypatch.delattr(os, "sched_setscheduler")
    before = psutil.Process().nice()
    with realtime_priority(True) as granted:
        during = psutil.Process().nice()
    after = psutil.Process().nice()
    # whether this OS user may raise a process's priority at all (root with CAP_SYS_NICE,
    # or an RLIMIT_NICE that allows it; `make test-loaded` takes both away), asked of a
    # child process as the session's own request would be
    allowed = subprocess.run([sys.executable, "-c", "import os; os.nice(-10)"],
                             capture_output=True).returncode == 0
    if allowed:
        assert granted == "nice -10" and during == -10
    else:
        assert granted.startswith("normal (priority refused")
    assert after == before
