"""``python -m experiment bench [--json]``: real-time step timing and fast-session speed.

1. A real-time run (default 128 s, bentinck2020 condition DI-td, virtual operator,
   frames drawn on SDL's dummy driver, or on a real display with ``--video x11`` /
   ``windows`` / ``cocoa`` at ``--size WxH`` [``--fullscreen``]): missed and doubled
   control steps (must be 0), step lateness p50 / p99 / max (target p99 < 1 ms), frames
   per second and frame time p50 / p99.  ``--loop process,single-thread`` runs the
   same run with each control loop in turn (the control process, and the older loop
   that draws between steps on one thread) so they compare under the same conditions.
   Baseline side by side: the same clock with ``spin_s = 0`` (sleep only) for 10 s
   without work.  The command ends with ``READY`` or ``NOT READY: <reason>``
   (:func:`experiment.preflight.readiness`: the protocol's timing limits and at least
   30 frames/s) and exits with :data:`hoid.exitcodes.ExitCode.TIMING` (8) when the first
   loop missed the target.
2. A fast-mode virtual-operator session of the whole protocol (all conditions, training
   included): wall time, runs, steps, µs per step.  Baseline side by side: the bare
   :class:`hoid.simulate.StepOperator` stepping the same number of samples, so the
   ratio shows the experiment's own overhead (plant, logging, journal, files).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "add_arguments", "realtime_bench", "session_bench", "sleep_baseline"]

#: keys of one real-time run in the JSON report
RUN_KEYS = ("steps", "missed_steps", "doubled_steps", "lateness_p50_ms", "lateness_p99_ms",
            "lateness_max_ms", "lateness_mean_ms", "frames", "frames_per_s", "frame_ms_p50",
            "frame_ms_p99", "frame_interval_ms_p99")


def add_arguments(b) -> None:
    """The options of ``python -m experiment bench`` (an argparse (sub)parser)."""
    b.add_argument("--json", action="store_true", help="print JSON instead of text")
    b.add_argument("--duration", type=float, default=128.0, help="real-time run length, s")
    b.add_argument("--protocol", default="bentinck2020", help="protocol (default: %(default)s)")
    b.add_argument("--spin", type=float, default=0.0005, help="spin part of each wait, s")
    b.add_argument("--priority", choices=["normal", "fifo"], default="fifo",
                   help="fifo: SCHED_FIFO real-time priority for the control loop (Linux, rtprio)")
    b.add_argument("--video", "--driver", dest="video", default="dummy",
                   help="SDL video driver of the window: dummy (default, no window), x11, "
                        "wayland, windows, cocoa")
    b.add_argument("--size", default="1280x800", type=_size,
                   help="window size WxH in px (default %(default)s)")
    b.add_argument("--fullscreen", action="store_true", help="fullscreen at the desktop size")
    b.add_argument("--loop", default="process", type=_loops,
                   help="control loop(s), comma-separated: process (default), thread, "
                        "single-thread (the older loop, as baseline)")
    b.add_argument("--skip-session", action="store_true", help="only the real-time run")
    b.add_argument("--skip-realtime", action="store_true", help="only the fast session")
    b.add_argument("--lsl", choices=["off", "on", "both"], default="off",
                   help="LSL signal outlet in the real-time runs: both = alternating off/on "
                        "pairs, medians compared (experiment.lsl_bench; needs manctl[lsl])")
    b.add_argument("--repeat", type=int, default=3, help="off/on pairs with --lsl (default 3)")
    b.add_argument("--skip-baseline", action="store_true",
                   help="no 10 s sleep-only clock baseline after the real-time run")


def _size(text: str) -> tuple[int, int]:
    import argparse

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size {text!r}: expected WIDTHxHEIGHT in px, "
                                         "e.g. 1920x1080") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"--size {text!r}: width and height must be > 0")
    return w, h


def _loops(text: str) -> tuple[str, ...]:
    import argparse

    from experiment.realtime import LOOPS

    out = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [v for v in out if v not in LOOPS]
    if bad or not out:
        raise argparse.ArgumentTypeError(f"--loop {text!r}: allowed: {', '.join(LOOPS)} "
                                         "(comma-separated)")
    return out


def _machine() -> dict[str, Any]:
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def sleep_baseline(duration: float = 10.0, fs: float = 100.0) -> dict[str, Any]:
    """The bare schedule with sleep only (no spin, no work): lateness statistics."""
    from experiment.runfile import timing_stats
    from experiment.timing import StepClock

    clock = StepClock(fs, spin_s=0.0)
    n = int(duration * fs)
    late = np.empty(n)
    wall = np.empty(n)
    clock.start(0.01)
    for k in range(n):
        wall[k], late[k] = clock.wait(k)
    return timing_stats(late, fs, wall)


def realtime_bench(duration: float = 128.0, protocol: str = "bentinck2020",
                   condition: str = "DI-td", spin_s: float = 0.0005,
                   priority: str = "normal", *, video: str = "dummy",
                   size: tuple[int, int] = (1280, 800), fullscreen: bool = False,
                   loop: str = "process", lsl_signal: dict | None = None) -> dict[str, Any]:
    """One real-time run drawn on SDL video driver ``video``; the run's timing statistics.
    ``lsl_signal``: push each step to this LSL signal outlet (:mod:`experiment.lsl`)."""
    os.environ["SDL_VIDEODRIVER"] = video
    from experiment.config import DisplayConfig
    from experiment.display import Display
    from experiment.inputs import VirtualInput, prepare_sdl_environment
    from experiment.protocol_adapter import load_spec
    from experiment.runloop import RunRequest, execute_run
    from experiment.virtual import OperatorFactory

    prepare_sdl_environment(headless=video == "dummy")
    spec = load_spec(protocol)
    meas = max(1.0, duration - spec.timing.run_in) if duration > spec.timing.run_in else duration
    run_in = duration - meas
    spec = spec.with_timing(run_in=run_in, measurement=meas)
    cond = spec.condition(condition)
    import pygame

    from hoid.errors import ParameterError

    try:
        # the single-thread loop flips on its control thread: a flip waiting for the
        # refresh would hold its steps, so it runs without vsync (as it always did)
        disp = Display(DisplayConfig(width_px=size[0], height_px=size[1], fullscreen=fullscreen,
                                     refresh_hz=60.0, vsync=loop != "single-thread"))
    except pygame.error as exc:
        raise ParameterError(f"--video {video}: cannot open a {size[0]}x{size[1]} window on "
                             f"SDL video driver {video!r}: {exc} (for x11: is DISPLAY set, "
                             "e.g. under xvfb-run?)") from None
    dev = VirtualInput(OperatorFactory())
    tmp = Path(tempfile.mkdtemp(prefix="manctl-bench-"))
    try:
        req = RunRequest(cond, "training", 1, 1, 1, tmp / "B_DI-td_train_r001.parquet",
                         {"subject": "B"}, seed=1, lsl_signal=lsl_signal)
        out = execute_run(spec, req, dev, display=disp, realtime=True, spin_s=spin_s,
                          priority=priority, loop=loop)
        size_shown = disp.size
    finally:
        disp.close()
        shutil.rmtree(tmp, ignore_errors=True)
    t = dict(out.timing)
    from experiment.preflight import judge

    check = judge(out.timing, spec.timing.limits(), rendered=True)
    t.update(duration_s=duration, video=video, size=list(size_shown), fullscreen=fullscreen,
             loop=loop, timing_ok=out.timing_verdict.get("ok"), ready=check.ok,
             not_ready=check.reasons, advice=check.advice)
    return t


def session_bench(protocol: str = "bentinck2020") -> dict[str, Any]:
    """A fast-mode virtual-operator session of ``protocol``; wall time and counts."""
    from experiment.protocol_adapter import load_spec
    from experiment.session import Session, SessionOptions

    spec = load_spec(protocol)
    tmp = Path(tempfile.mkdtemp(prefix="manctl-bench-"))
    try:
        t0 = time.perf_counter()
        code = Session(spec, SessionOptions(tmp, "S01", input_kind="virtual", fast=True,
                                            log=lambda s: None)).run()
        wall = time.perf_counter() - t0
        m = json.loads((tmp / "S01" / "session.json").read_text())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    steps = sum(r["n_samples"] or 0 for r in m["runs"])
    base = _operator_baseline(spec, min(steps, 100_000))
    return {"protocol": protocol, "exit_code": code, "wall_s": wall, "runs": len(m["runs"]),
            "steps": steps, "us_per_step": 1e6 * wall / max(steps, 1),
            "operator_only_us_per_step": base,
            "overhead_ratio": (1e6 * wall / max(steps, 1)) / base if base else None,
            "steady": {k: v["steady"] for k, v in m["conditions"].items()}}


def _operator_baseline(spec, n: int) -> float:
    """µs per step of the bare StepOperator (DI-td-like condition of the spec)."""
    from experiment.runloop import forcing_arrays
    from experiment.virtual import make_operator

    cond = spec.conditions[-1]
    op, _ = make_operator(cond, spec.timing.fs, 1)
    ft, _, n_prev = forcing_arrays(spec, cond, cond.condition.target_realisations[0])
    n = min(n, len(ft) - n_prev - 1)
    step = op.step
    t0 = time.perf_counter()
    x = 0.0
    for k in range(n):
        x = 0.999 * x + 0.001 * step(ft[k:k + n_prev + 1], x)
    return 1e6 * (time.perf_counter() - t0) / n


def main(args) -> int:
    res: dict[str, Any] = {"machine": _machine()}
    if args.lsl != "off" and not args.skip_realtime:
        from experiment.lsl_bench import lsl_comparison

        res["lsl"] = lsl_comparison(
            realtime_bench, ("off", "on") if args.lsl == "both" else ("on",), args.repeat,
            duration=args.duration, protocol=args.protocol, spin_s=args.spin,
            priority=args.priority, video=args.video, size=args.size,
            fullscreen=args.fullscreen, loop=args.loop[0])
        for mode in ("off", "on"):
            if mode in res["lsl"]:
                r = res["lsl"][mode]
                print(f"LSL {mode}: missed steps {r['missed_steps']} (median "
                      f"{r['median_missed_steps']:g}), lateness p99 ms "
                      f"{[round(x, 3) for x in r['lateness_p99_ms']]} (median "
                      f"{r['median_lateness_p99_ms']:.3f})", flush=True)
    if not args.skip_realtime:
        runs = {}
        for loop in args.loop:
            rt = realtime_bench(args.duration, args.protocol, spin_s=args.spin,
                                priority=args.priority, video=args.video, size=args.size,
                                fullscreen=args.fullscreen, loop=loop)
            runs[loop] = {k: rt.get(k) for k in RUN_KEYS + ("priority", "timing_ok", "ready")}
            if len(runs) == 1:
                res.update({k: rt.get(k) for k in RUN_KEYS})
                first = rt
                res.update(loop=loop, video=rt["video"], size=rt["size"],
                           fullscreen=rt["fullscreen"])
        if len(runs) > 1:
            res["by_loop"] = runs
        res["realtime_duration_s"] = args.duration
        res["spin_s"] = args.spin
        res["priority"] = runs[args.loop[0]]["priority"]
        try:
            res["load_average"] = os.getloadavg()
        except OSError:
            pass
        if not args.skip_baseline:
            res["baseline_sleep_only"] = sleep_baseline(min(10.0, args.duration))
        res["ready"] = bool(first["ready"])
        res["verdict"] = ("READY" if first["ready"]
                          else "NOT READY: " + "; ".join(first["not_ready"]))
        res["advice"] = first["advice"]
    if not args.skip_session:
        res["session"] = session_bench(args.protocol)
    if args.json:
        print(json.dumps(res))
    else:
        if "steps" in res:
            print(f"real-time run {res['realtime_duration_s']:g} s on {res['video']} "
                  f"{res['size'][0]}x{res['size'][1]}{' fullscreen' if res['fullscreen'] else ''}"
                  f", priority {res['priority']}:")
            for loop, r in (res.get("by_loop") or {res["loop"]: res}).items():
                fr = (f"{r['frames']} frames ({r['frames_per_s']:.1f}/s, frame p50 "
                      f"{r['frame_ms_p50']:.1f} ms, p99 {r['frame_ms_p99']:.1f} ms)"
                      if r["frames"] else "no frames")
                print(f"  loop {loop}: {r['steps']} steps, missed {r['missed_steps']}, doubled "
                      f"{r['doubled_steps']}, lateness p50 {r['lateness_p50_ms']:.3f} ms, "
                      f"p99 {r['lateness_p99_ms']:.3f} ms, max {r['lateness_max_ms']:.3f} ms, "
                      f"{fr}")
            b = res.get("baseline_sleep_only")
            if b:
                print(f"  baseline (sleep only, no spin, no work): p50 {b['lateness_p50_ms']:.3f} ms, "
                      f"p99 {b['lateness_p99_ms']:.3f} ms, max {b['lateness_max_ms']:.3f} ms, "
                      f"missed {b['missed_steps']}")
        if "session" in res:
            s = res["session"]
            print(f"fast session {s['protocol']}: {s['wall_s']:.1f} s wall, {s['runs']} runs, "
                  f"{s['steps']} steps, {s['us_per_step']:.1f} us/step (operator alone "
                  f"{s['operator_only_us_per_step']:.1f} us/step)")
        if "verdict" in res:
            for line in res["advice"]:
                print(f"  fix: {line}")
            print(res["verdict"])
    from hoid.exitcodes import ExitCode

    return ExitCode.OK if res.get("ready", True) else ExitCode.TIMING
