"""One tracking run: the fixed-rate control loop, frames, crash journal, timing verdict.

Per step k: wait for slot k on the absolute schedule
(:class:`~experiment.timing.StepClock`); handle events; the operator sees
``x_k⁻ = C s_k + D v_{k−1}`` (= ``x_k`` for strictly proper plants) and the preview
``f_t[k … k + τ_p·fs]``; it sets ``u_k``; the plant is stepped with ``v_k = u_k + f_d_k``
(exact ZOH) giving ``x_k``; ``e_k = f_t_k − x_k``; the row goes to the journal, which is
fsynced every ~1 s.

Where the steps run (``loop``):

* ``"process"`` (default for real-time runs): the control loop has its own process and
  nothing the window does can delay it (:mod:`experiment.realtime` says why);
* ``"thread"``: the same loop in a thread of this process (benchmark comparison);
* ``"single-thread"``: steps and frames on one thread, a frame drawn in the gap after a
  step when the measured drawing time fits -- on a real display a window-surface update
  takes longer than the gap and steps are lost; kept as the benchmark's baseline.
  Fast mode (no waiting, virtual operator) always runs this loop, without frames.

After the run its timing statistics are checked against the protocol's limits
(:func:`~experiment.timing.timing_verdict`): a run that recorded every sample but failed
them is stored with status ``"timing"``.  When the journal cannot be written (disk full,
I/O error) the run stops at once and the outcome names the file.
"""

from __future__ import annotations

import collections
import gc
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from hoid.provenance import utc_now

from experiment import runfile as rf
from experiment.inputs import InputDevice
from experiment.plan import ConditionSpec, SessionSpec
from experiment.control_step import (CONTROL_COLUMNS, LSL_LAST, N_STATE, T0, RunEvents,
                                     ControlStep, StopRun)
from experiment.journal_writer import JournalWriter
from experiment.realtime import LOOPS, ControlWorker, LoopResult, overlay, run_controlled
from experiment.realtime_control import ControlPlan
from experiment.timing import (StepClock, frame_stats, realtime_priority, timing_verdict)

__all__ = ["RunRequest", "RunOutcome", "execute_run", "forcing_arrays"]


def _warm_up_arrow() -> None:
    # the first IPC stream of a process costs ~0.5 s of lazy initialisation in pyarrow;
    # pay it at import, not between t0 and the first control step
    import pyarrow as pa

    schema = rf.run_schema({"warm": "up"})
    w = pa.ipc.new_stream(pa.BufferOutputStream(), schema)
    w.write_batch(pa.RecordBatch.from_arrays(
        [pa.array(np.zeros(2, dtype=np.int64 if t == pa.int64() else np.float64), type=t)
         for _, t, _, _ in rf.COLUMNS], schema=schema))
    w.close()


_warm_up_arrow()


@dataclass
class RunRequest:
    """What to run and where to store it."""

    condition: ConditionSpec
    phase: str
    realisation: int
    run_index: int
    condition_run_index: int | None
    path: Path
    base_meta: Mapping[str, Any]
    seed: int = 0
    #: timing limits (``max_missed_steps``, ``max_lateness_p99_ms``); default: the spec's
    #: ``timing.limits()``
    timing_limits: Mapping[str, float] | None = None
    #: push every step to this LSL signal outlet (:func:`experiment.lsl.signal_spec`)
    lsl_signal: Mapping[str, Any] | None = None


@dataclass
class RunOutcome:
    """How a run ended.

    ``status``: complete / timing / aborted / invalid, or partial when the run file could
    not be written (the journal is kept; ``recover`` turns it into a partial run).
    ``timing``: step and frame statistics; ``timing_verdict``: ``{"ok", "reasons",
    "limits"}`` against the protocol's limits (``ok`` False: the session shows the
    reasons, does not count the run for the steady rule and repeats it).
    ``io_error``: ``{"path": file, "error": message}`` when the journal or the run file
    could not be written (disk full, I/O error): the run stopped at once.
    """

    status: str
    path: Path
    n_samples: int
    reason: str | None = None
    var_e: float | None = None
    var_u: float | None = None
    rms_e: float | None = None
    timing: dict[str, Any] = field(default_factory=dict)
    timing_verdict: dict[str, Any] = field(default_factory=dict)
    io_error: dict[str, str] | None = None


def forcing_arrays(spec: SessionSpec, cond: ConditionSpec, realisation: int
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """``f_t`` over the run plus τ_p of preview beyond its end, ``f_d``, and ``n_preview``.

    Sample ``k`` of ``f_t`` is ``f_t(k/fs)``; the preview at step ``k`` is the view
    ``f_t[k : k + n_preview + 1]`` (no copy).
    """
    n = spec.timing.n_samples
    n_prev = int(round(cond.condition.preview_time * spec.timing.fs))
    t = np.arange(n + n_prev) / spec.timing.fs
    ft = cond.target(realisation).signal(t)
    if cond.condition.disturbance:
        fd = cond.disturbance_input.signal(t[:n])
    else:
        fd = np.zeros(n)
    return ft, fd, n_prev


class _JournalFailed(Exception):
    pass


def execute_run(spec: SessionSpec, req: RunRequest, device: InputDevice, *,
                display: Any | None = None, realtime: bool = True, spin_s: float = 0.0005,
                priority: str = "normal",
                poll_events: Callable[[], list] | None = None,
                on_step: Callable[[int], None] | None = None,
                on_frame: Callable[[int], None] | None = None,
                loop: str = "process", worker: ControlWorker | None = None,
                confirm: Callable[[bool], None] | None = None,
                on_progress: Callable[[int, np.ndarray], None] | None = None,
                stop_reason: Callable[[], str | None] | None = None,
                on_event: Callable[[dict[str, Any]], None] | None = None) -> RunOutcome:
    """Run one tracking run and write its run file.

    Parameters
    ----------
    spec, req : SessionSpec, RunRequest
    device : InputDevice
    display : experiment.display.Display, optional
        Frames are drawn when given (and ``realtime``).
    realtime : bool
        False: fast mode, no waiting (virtual operator only).
    priority : {"normal", "fifo"}
        "fifo": SCHED_FIFO for the control loop where the OS grants it (recorded).
    poll_events : callable, optional
        Returns pending pygame events (default: the display's ``events()`` when one is
        open, else none).  Esc asks for confirmation (Y/Enter ends the run as
        ``aborted``, N/Esc continues); window close (or SIGTERM, which SDL turns into
        it) ends it as ``aborted``; a lost device ends it as ``invalid``.
    on_step : callable, optional
        Called with k after every step, inside the control loop (tests and demos use it
        to act mid-run).  With ``loop="process"`` it runs in the control process and is
        pickled there with cloudpickle.
    on_frame : callable, optional
        Called with the frame number after every frame (window side; tests).
    stop_reason : callable, optional
        Why the session is stopping (``"SIGTERM"``, ``"SIGHUP"``, ...), ``None`` if it is
        not: a run that a stop request ended is recorded with that reason, not as a
        window close.
    loop : {"process", "thread", "single-thread"}
        Where the steps of a real-time run run (module docstring).
    worker : experiment.realtime.ControlWorker, optional
        A control process kept for the runs of a session (``loop="process"``); it saves
        starting one (about 1 s) before each run.
    confirm : callable, optional
        Shows the Esc confirmation ("End this run? Y/N") somewhere other than the
        subject's screen: called with True when it is asked, False when it is answered
        (e.g. the researcher's terminal). Without it the question is drawn over the
        tracking display. Only the control-process and thread loops use it.
    on_progress : callable, optional
        The researcher's live view: called about twice a second with the steps done and
        the control columns (:func:`experiment.realtime.run_controlled`); control-process
        and thread loops only.
    on_event : callable, optional
        Called in this process, while the run goes on, with each run event the control
        step noted (Esc pressed, its answer, the joystick lost: ``{"what", "k",
        "lsl_time", ...}``, :class:`experiment.control_step.RunEvents`); every loop.
    """
    if loop not in LOOPS:
        raise ValueError(f"loop={loop!r}; allowed: {', '.join(LOOPS)}")
    cond = req.condition
    fs = spec.timing.fs
    n = spec.timing.n_samples
    ft, fd, n_prev = forcing_arrays(spec, cond, req.realisation)
    device.start_run(condition=cond, fs=fs, seed=req.seed)
    limits = req.timing_limits if req.timing_limits is not None else spec.timing.limits()
    render = display is not None and realtime
    if poll_events is None:
        if display is not None:
            poll_events = display.events
        else:
            poll_events = list
    use = loop if realtime else "single-thread"
    meta = _run_meta(spec, req, device, display.meta() if render else {"rendered": False})
    cols = _columns(n, fs, ft, fd)
    batch = max(1, int(round(fs)))  # ~1 s per fsynced journal batch
    if not realtime:
        batch = max(batch, 20 * batch)  # fast mode: fewer, larger fsyncs
    mode = "realtime" if realtime else "fast"
    jpath = rf.journal_path(req.path)

    def make_journal(t0_unix: float) -> rf.Journal:
        try:
            return rf.Journal(jpath, {**meta, "timing": {"mode": mode, "t0_unix": t0_unix,
                                                          "loop": use}}, batch)
        except (OSError, rf.JournalWriteError) as exc:
            raise _JournalFailed(exc) from exc

    try:
        if use == "single-thread":
            res = _inline_loop(spec, cond, ft, fd, n_prev, device, cols, make_journal, batch,
                               display=display if render else None, realtime=realtime,
                               spin_s=spin_s, priority=priority, poll_events=poll_events,
                               on_step=on_step, on_frame=on_frame, lsl_signal=req.lsl_signal,
                               on_event=on_event)
        else:
            plan = ControlPlan(n=n, fs=fs, n_prev=n_prev, ft=ft, fd=fd, plant=cond.condition.plant,
                               device=device, spin_s=spin_s, priority=priority,
                               on_step=on_step, lsl_signal=req.lsl_signal)
            res = run_controlled(
                plan, fixed={c: cols[c] for c in ("k", "t", "f_t", "f_d")},
                ctrl_out={c: cols[c] for c in CONTROL_COLUMNS}, make_journal=make_journal,
                batch=batch, display=display if render else None, display_mode=cond.condition.display,
                poll_events=poll_events, window_device=device, on_frame=on_frame, loop=use,
                worker=worker, confirm=confirm, on_progress=on_progress, on_event=on_event)
    except _JournalFailed as jf:  # the journal could not even be created: nothing recorded
        exc = jf.args[0]
        return RunOutcome("partial", req.path, 0,
                          f"run not started: cannot write its journal {jpath}: {exc}",
                          timing=rf.timing_stats(np.zeros(0), fs),
                          io_error={"path": str(jpath), "error": str(exc)})
    why = stop_reason() if stop_reason is not None else None
    if why and res.status == "aborted" and res.reason == "window closed":
        res.reason = f"session stopped ({why})"
    return _finish(spec, req, meta, cols, res, realtime, spin_s, limits, use)


def _run_meta(spec: SessionSpec, req: RunRequest, device: InputDevice,
              display_meta: Mapping[str, Any]) -> dict[str, Any]:
    """The run's metadata as it is known at its start (status ``partial``)."""
    cond, c, timing = req.condition, req.condition.condition, spec.timing
    meta = dict(req.base_meta)
    meta.update(
        run_index=req.run_index, condition_run_index=req.condition_run_index, phase=req.phase,
        status="partial", condition=cond.meta(), plant=c.plant.to_dict(),
        preview_time=c.preview_time, display_mode=c.display,
        forcing={"target": cond.forcing_meta("target", req.realisation),
                 "disturbance": cond.forcing_meta("disturbance") if c.disturbance else None},
        fs=timing.fs, run_in=timing.run_in, measurement=timing.measurement,
        duration=timing.duration, input=device.meta(), display=dict(display_meta),
        started_utc=utc_now(),
    )
    return meta


def _columns(n: int, fs: float, ft: np.ndarray, fd: np.ndarray) -> dict[str, np.ndarray]:
    """The run's columns: ``k``, ``t``, ``f_t``, ``f_d`` filled, the control step's zero."""
    cols = {name: np.zeros(n, dtype=np.int64 if name == "k" else np.float64)
            for name in rf.COLUMN_NAMES}
    cols["k"][:] = np.arange(n)
    cols["t"][:] = cols["k"] / fs
    cols["f_t"][:] = ft[:n]
    cols["f_d"][:] = fd
    return cols


def _finish(spec, req, meta, cols, res: LoopResult, realtime: bool, spin_s: float,
            limits, loop: str) -> RunOutcome:
    fs = spec.timing.fs
    n_done = res.n_done
    status, reason = res.status, res.reason
    if res.io_error is not None and status == "aborted":
        reason = (f"stopped at once: cannot write {res.io_error['path']}: "
                  f"{res.io_error['error']}")
    out = {c: a[:n_done] for c, a in cols.items()}
    timing = rf.timing_stats(out["lateness"], fs, out["t_wall"])
    frames = frame_stats(res.frame_t, res.frame_ms, n_done / fs,
                         (meta.get("display") or {}).get("refresh_hz"))
    timing.update(t0_unix=res.t0_unix, mode="realtime" if realtime else "fast", spin_s=spin_s,
                  priority=res.priority, loop=loop, **frames)
    if realtime:  # the set-up's own delays (experiment.runfile.quality); none in fast mode
        from experiment.runfile.quality import display_delay, input_age

        timing.update(display_delay(res.frame_t, res.frame_k, res.frame_ms, out["t_wall"]))
        timing.update(input_age(res.event_t, out["t_wall"]))
    verdict = timing_verdict(timing, limits, realtime=realtime)
    if status == "complete" and not verdict["ok"]:
        status = "timing"
        reason = "control-loop timing outside the protocol's limits: " + "; ".join(
            verdict["reasons"])
    disp = meta.get("display") or {}
    if disp.get("visible_range_in"):  # steps whose marker was out of view (edge marker shown)
        lo, hi = disp["visible_range_in"]
        comp = meta.get("display_mode") == "compensatory"
        cur = out["x"] - out["f_t"] if comp else out["x"]
        disp["out_of_view_steps"] = {
            "cursor": int(np.count_nonzero((cur < lo) | (cur > hi))),
            "target": None if comp else int(np.count_nonzero((out["f_t"] < lo) | (out["f_t"] > hi)))}
    var_e = var_u = rms = None
    sl = rf.measurement_slice({"fs": fs, "run_in": spec.timing.run_in, "measurement": spec.timing.measurement})
    e_m, u_m = out["e"][sl], out["u"][sl]
    if e_m.size > 1:
        var_e, var_u = float(np.var(e_m)), float(np.var(u_m))
        rms = float(np.sqrt(np.mean(e_m ** 2)))
    if res.lsl_clock is not None:
        from experiment.lsl import clock_meta

        first, last, anchor_end = res.lsl_clock
        meta["lsl_clock"] = clock_meta(first, last, out["t_wall"], anchor_end)
    meta.update(status=status, status_reason=reason, timing=timing, timing_verdict=verdict,
                ended_utc=utc_now(), extra={"var_e": var_e, "var_u": var_u, "rms_e": rms,
                                         "seed": req.seed},
                frames={"t": [round(t, 6) for t in res.frame_t], "k": list(res.frame_k),
                        "ms": [round(m, 4) for m in res.frame_ms]})
    io_error = res.io_error
    try:
        rf.write_run(req.path, out, meta)
    except (OSError, rf.JournalWriteError) as exc:  # disk full / I/O error at the end: the journal keeps the rows
        what = (exc.strerror or str(exc)) if type(exc) is not rf.JournalWriteError \
            and isinstance(exc, OSError) else str(exc)  # the path is given once, as "path"
        io_error = io_error or {"path": str(req.path), "error": what}
        status = "partial"
        jp = rf.journal_path(req.path)
        try:  # say what the journal holds: a disk full from the first block left it none
            kept = len(rf.read_journal(jp)[0]["k"])
        except (OSError, rf.RunFileError):
            kept = None
        if kept == 0:
            reason = (f"run file {req.path} not written ({exc}), and its journal {jp} holds no "
                      f"samples: nothing of the {n_done} recorded steps reached the disk")
        else:
            held = "what was recorded" if kept is None else f"{kept} of the {n_done} recorded samples"
            reason = (f"run file {req.path} not written ({exc}); the journal {jp} keeps {held}: "
                      f"run `python -m experiment recover {req.path.parent}` when there is space")
    else:
        rf.journal_path(req.path).unlink(missing_ok=True)
        rf.fsync_dir(req.path.parent)
    return RunOutcome(status, req.path, n_done, reason, var_e, var_u, rms, timing, verdict,
                      io_error)


def _inline_loop(spec, cond, ft, fd, n_prev, device, cols, make_journal, batch, *, display,
                 realtime: bool, spin_s: float, priority: str, poll_events, on_step,
                 on_frame, lsl_signal=None, on_event=None) -> LoopResult:
    """Steps and frames on one thread (fast mode; the single-thread baseline)."""
    fs = spec.timing.fs
    n = len(cols["k"])
    state = np.zeros(N_STATE)
    ctrl = [cols[c] for c in CONTROL_COLUMNS]
    signal = None
    if lsl_signal is not None:
        from experiment.lsl import signal_pusher

        signal = signal_pusher(dict(lsl_signal), state, sampled=realtime)
    step = ControlStep(cond.condition.plant, fs, device, ft, fd, n_prev, ctrl, state, signal,
                       event_clock=None if signal is None else signal.clock)
    run_events = RunEvents(state, on_event) if on_event is not None else None
    clock = StepClock(fs, spin_s=spin_s, realtime=realtime)
    # t0 is set before the journal is created so that the journal records it; the 0.25 s
    # lead covers creating and fsyncing the journal (real time only)
    clock.start(delay=0.25 if realtime else 0.0)
    state[T0] = clock.t0  # the LSL signal places the steps' t_wall on its clock from it
    writer = JournalWriter(make_journal(clock.t0_unix), state,
                           {c: cols[c] for c in ("k", "t", "f_t", "f_d")}, ctrl, batch,
                           threaded=realtime)
    res = LoopResult("complete", None, 0, clock.t0_unix, "normal")
    frames = _InlineFrames(display, cond, ft, n_prev, fs, clock, spin_s, res, on_frame,
                           step) if display is not None else None
    k = 0
    poll_every = 1 if realtime else 50
    gc_was_enabled = gc.isenabled()
    gc.disable()  # no collector pauses inside the control loop
    prio = realtime_priority(priority == "fifo" and realtime)
    res.priority = prio.__enter__()
    try:
        for k in range(n):
            t_wall, late = clock.wait(k)
            step.check_stop()
            if k % poll_every == 0:
                step.events(poll_events())
                if run_events is not None:
                    run_events.poll()
            x = step(k, t_wall, late)
            if not realtime and (k + 1) % batch == 0:
                writer.poll(k + 1)  # fast mode journals in the loop (experiment.journal_writer)
            if on_step is not None:
                on_step(k)
            if frames is not None:
                frames.maybe_draw(k, t_wall, x)
        k = n
    except StopRun as st:
        res.status, res.reason = st.status, st.reason
    except BaseException:
        # an unexpected error or Ctrl-C: keep every recorded row in the journal, which
        # `recover` / `--resume` turn into a partial run
        writer.finish(k)
        raise
    finally:
        prio.__exit__(None, None, None)
        if gc_was_enabled:
            gc.enable()
    if run_events is not None:  # the event that ended the run
        run_events.poll()
    res.n_done = k if res.status != "complete" else n
    if state[LSL_LAST] != 0.0:
        from experiment.lsl import lsl_clock_result

        res.lsl_clock = lsl_clock_result(state, realtime)
    writer.finish(res.n_done)
    res.io_error = writer.io_error()
    return res


class _InlineFrames:
    """Frames of the single-thread loop: one is drawn in the gap after a step when the
    expected drawing time fits before the next slot."""

    def __init__(self, display, cond, ft, n_prev, fs, clock, spin_s, res: LoopResult,
                 on_frame, step: ControlStep):
        self.display, self.mode, self.ft, self.n_prev, self.fs = (display, cond.condition.display, ft,
                                                                  n_prev, fs)
        self.clock, self.spin_s, self.res, self.on_frame, self.step = (clock, spin_s, res,
                                                                       on_frame, step)
        self.frame_dt = 1.0 / display.refresh_hz
        self.next_frame = 0.0
        # expected drawing time: 1.2 x the longest of the last 30 frames, but at most
        # 0.7 T_s so that one outlier (a preempted frame) cannot stop the drawing for good
        self.recent = collections.deque([0.002], maxlen=30)
        self.draw_cost = 0.0024
        self.draw_cap = 0.7 / fs

    def maybe_draw(self, k: int, t_wall: float, x: float) -> None:
        if t_wall < self.next_frame or self.clock.remaining(k + 1) <= self.draw_cost + self.spin_s:
            return
        d, res = self.display, self.res
        t_a = time.perf_counter()
        d.renderer.draw_tracking(d.surface, self.mode, self.ft[k:k + self.n_prev + 1], self.fs, x)
        if self.step.confirming:
            overlay(d.renderer, d.surface, "End this run?  Y = yes, N = continue")
        d.flip()
        cost = time.perf_counter() - t_a
        res.frame_t.append(t_a - self.clock.t0)
        res.frame_k.append(k)
        res.frame_ms.append(cost * 1e3)
        self.recent.append(cost)
        self.draw_cost = min(1.2 * max(self.recent), self.draw_cap)
        if self.on_frame is not None:
            self.on_frame(len(res.frame_t) - 1)
        self.next_frame += self.frame_dt
        if self.next_frame < t_wall:
            self.next_frame = t_wall + self.frame_dt
