"""Real-time runs whose control loop no drawing can delay.

The 100 Hz control loop (input sampling, plant step, virtual operator, hand-off of
each row to the journal) runs in its **own process**, started with the ``spawn`` method
(as on Windows and macOS); the window process draws frames of the latest state, pumps
the window's events and forwards keys, mouse motion and window close to the control
process, and a journal thread in the window process writes each ~1 s block the control
loop has finished to the crash journal.  The two share the run's columns and a few
state numbers in shared memory (:mod:`experiment.realtime_control`).

Why a process, not a thread, and not one loop: a window-surface update on a real X
server takes 13–30 ms at 1920×1080 (more with a compositor or a 4K screen), so one
thread that draws between steps loses steps.  A control *thread* escapes the flip, but
not the GIL: the window thread holds it while it draws, pumps events or collects
garbage, and the control thread waits for it (up to the 5 ms switch interval) --
measured under Xvfb at 1920×1080 it misses steps at normal priority and reaches
milliseconds of lateness even with SCHED_FIFO, and it cannot sample the joystick at
100 Hz, as SDL updates joystick state only in the event pump of the window's thread.
A control *process* has its own interpreter, garbage collector and SDL joystick
subsystem: nothing in the window process can block it, and with SCHED_FIFO its lateness
is a few microseconds (numbers in ``docs/benchmarks.md``).  Its costs: about 1 s to start
(imports; the first frame is on the screen meanwhile) and state shared explicitly.

A real joystick is seen by every process; SDL *virtual* joysticks (tests, demos) are
mirrored into the control process (:mod:`experiment.virtual_joystick`).

The loop also runs in a thread (``loop="thread"``) for comparison in the benchmark;
``loop="single-thread"`` is the older loop that steps and draws on one thread
(:mod:`experiment.runloop`), kept as the benchmark's baseline.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from experiment import realtime_control as rc
from experiment import runfile as rf
from experiment.control_step import RunEvents
from experiment.journal_writer import JournalWriter

__all__ = ["LoopResult", "ControlLoopError", "ControlWorker", "run_controlled", "LOOPS"]

LOOPS = ("process", "thread", "single-thread")
_LEAD_S = 0.25  # from "go" to the first step: creating and fsyncing the journal
_START_TIMEOUT_S = 120.0


class ControlLoopError(RuntimeError):
    """The control loop failed with an error that could not be passed back as it was."""


@dataclass
class LoopResult:
    """How the steps of a run went (filled in by whichever loop ran them)."""

    status: str
    reason: str | None
    n_done: int
    t0_unix: float
    priority: str
    frame_t: list[float] = field(default_factory=list)
    frame_k: list[int] = field(default_factory=list)
    frame_ms: list[float] = field(default_factory=list)
    io_error: dict[str, str] | None = None
    #: LSL time of the first and last step and, in real time, ``T0 + lsl_minus_perf()``
    #: read after the run (LSL signal outlet on; :func:`experiment.lsl.clock_meta`), else None
    lsl_clock: tuple[float, float, float | None] | None = None
    #: when each key or mouse event reached the window's queue, s since t0 (input age)
    event_t: list[float] = field(default_factory=list)


_FORWARD: set[int] = set()


def _forward_types() -> set[int]:
    import pygame as pg

    if not _FORWARD:
        _FORWARD.update({pg.KEYDOWN, pg.KEYUP, pg.MOUSEMOTION, pg.QUIT})
    return _FORWARD


def _attrs(ev) -> dict[str, Any]:
    d = {}
    for a in ("key", "pos", "rel", "buttons", "mod", "instance_id", "device_index"):
        if hasattr(ev, a):
            d[a] = getattr(ev, a)
    return d


def run_controlled(plan: rc.ControlPlan, *, fixed: Mapping[str, np.ndarray],
                   ctrl_out: Mapping[str, np.ndarray],
                   make_journal: Callable[[float], rf.Journal], batch: int,
                   display: Any | None, display_mode: str,
                   poll_events: Callable[[], list], window_device: Any,
                   on_frame: Callable[[int], None] | None = None,
                   loop: str = "process", worker: "ControlWorker | None" = None,
                   confirm: Callable[[bool], None] | None = None,
                   on_progress: Callable[[int, np.ndarray], None] | None = None,
                   on_event: Callable[[dict[str, Any]], None] | None = None) -> LoopResult:
    """Run the control loop in its own process (or thread) and draw frames meanwhile.

    Parameters
    ----------
    plan : ControlPlan
    fixed : mapping
        Columns known before the run (``k``, ``t``, ``f_t``, ``f_d``), length ``n``.
    ctrl_out : mapping
        Arrays of :data:`~experiment.realtime_control.CONTROL_COLUMNS` (length ``n``) to
        receive what the control loop recorded.
    make_journal : callable
        ``make_journal(t0_unix)`` creates the run's crash journal.
    display : experiment.display.Display or None
        Frames are drawn when given.
    poll_events : callable
        The window's pending events; each is also shown to ``window_device`` (the
        session's copy of the input device, e.g. to follow joystick hot-plug).
    on_frame : callable, optional
        Called with the frame number after each frame (tests inject stalls here).
    worker : ControlWorker, optional
        A control process kept for several runs; without it (or when it cannot take
        this run) one is started for this run and ended after it.
    confirm : callable, optional
        Called with True when the Esc confirmation is asked and False when it is
        answered, instead of drawing it over the subject's display.
    on_progress : callable, optional
        Called about twice a second (window side) with the steps done so far and the
        control columns (rows in :data:`~experiment.control_step.CONTROL_COLUMNS` order;
        read only the first ``k_done``): the researcher's live status line.
    on_event : callable, optional
        Called here (window side) with each run event the control step noted, within a
        frame of it (:class:`experiment.control_step.RunEvents`).
    """
    if loop not in ("process", "thread"):
        raise ValueError(f"loop={loop!r}; run_controlled runs 'process' or 'thread'")
    from experiment import virtual_joystick

    n = plan.n
    forward = _forward_types()
    outcome: dict[str, Any] = {}
    own_worker = None
    if loop == "process":
        import cloudpickle

        payload = cloudpickle.dumps(plan)
        if worker is None or not worker.usable(n):
            worker = own_worker = ControlWorker(n)
        state, ctrl = worker.state, worker.ctrl[:, :n]
        state[:] = 0.0
        ev_w, res_r = worker.events, worker.results
        worker.jobs.send_bytes(payload)
        proc = worker

        def send(ev) -> None:
            if ev.type in forward:
                ev_w.send((ev.type, _attrs(ev)))
    else:
        import pygame

        state = np.zeros(rc.N_STATE)
        ctrl = np.zeros((len(rc.CONTROL_COLUMNS), n))
        q: queue.SimpleQueue = queue.SimpleQueue()

        def forwarded() -> list:
            evs = []
            while True:
                try:
                    evs.append(q.get_nowait())
                except queue.Empty:
                    return evs

        def thread_main() -> None:
            try:
                s, r, g = rc.control_loop(plan, state, ctrl, forwarded=forwarded)
                outcome.update(status=s, reason=r, priority=g)
            except BaseException as exc:  # reported by the window side
                outcome.update(error=repr(exc), exception_obj=exc)
            finally:
                state[rc.DONE] = 1.0

        proc = threading.Thread(target=thread_main, name="manctl-control", daemon=True)
        proc.start()
        joy = {pygame.JOYDEVICEADDED, pygame.JOYDEVICEREMOVED}

        def send(ev) -> None:
            if ev.type in forward or ev.type in joy:
                q.put(ev)

    # events of the start-up wait are held back until the control loop is ready: a
    # control process clears what is queued for it when it takes a job, and a window
    # close or Esc pressed while it starts must still reach this run
    held: list | None = []

    import pygame as _pg

    timed = {_pg.KEYDOWN, _pg.KEYUP, _pg.MOUSEMOTION}
    t_start = [0.0]  # t0 on the perf_counter clock, once known

    def pump() -> None:
        for ev in poll_events():
            window_device.handle_event(ev)
            if held is None:
                if ev.type in timed:  # when it reached SDL's queue, s since t0
                    queued = max(0, _pg.time.get_ticks() - getattr(ev, "timestamp", 0)) / 1e3 \
                        if getattr(ev, "timestamp", 0) else 0.0
                    res.event_t.append(time.perf_counter() - t_start[0] - queued)
                send(ev)
            else:
                held.append(ev)
        virtual_joystick.sync()

    render = display is not None
    res = LoopResult("aborted", None, 0, 0.0, "normal")
    drain: JournalWriter | None = None
    clock = time.perf_counter
    try:
        if render:  # the first picture stays up while the control process starts
            display.renderer.draw_tracking(display.surface, display_mode,
                                           plan.ft[:plan.n_prev + 1], plan.fs, 0.0)
            display.flip()
        t_end = time.monotonic() + _START_TIMEOUT_S
        while state[rc.READY] == 0.0:
            if not proc.is_alive() or time.monotonic() > t_end:
                state[rc.STOP] = rc.STOP_WINDOW
                state[rc.GO] = 1.0
                _wait_done(proc, state)
                err = _start_failure(loop, outcome, res_r if loop == "process" else None)
                if loop == "process":
                    proc.close()
                raise err
            pump()
            time.sleep(0.005)
        for ev in held:
            send(ev)
        held = None
        t0 = clock() + _LEAD_S
        t_start[0] = t0
        res.t0_unix = time.time() + _LEAD_S
        state[rc.T0], state[rc.T0_UNIX] = t0, res.t0_unix
        journal = make_journal(res.t0_unix)
        drain = JournalWriter(journal, state, fixed, ctrl, batch)
        state[rc.GO] = 1.0
        frame_dt = 1.0 / display.refresh_hz if render else 0.01
        next_frame = 0.0
        i = 0
        asking = False  # the Esc confirmation is being asked (shown by ``confirm``)
        next_progress = 0.0
        run_events = RunEvents(state, on_event) if on_event is not None else None
        while state[rc.DONE] == 0.0 and proc.is_alive():
            now = clock() - t0
            if on_progress is not None and now >= next_progress:
                on_progress(int(state[rc.K_DONE]), ctrl)
                next_progress = now + 0.5
            if render and now >= next_frame:
                kd = int(state[rc.K_DONE])
                k = max(kd - 1, 0)
                x = float(ctrl[1, k]) if kd else 0.0
                t_a = clock()
                display.renderer.draw_tracking(display.surface, display_mode,
                                               plan.ft[k:k + plan.n_prev + 1], plan.fs, x)
                if state[rc.CONFIRM] != 0.0 and confirm is None:
                    overlay(display.renderer, display.surface,
                            "End this run?  Y = yes, N = continue")
                display.flip()
                res.frame_ms.append((clock() - t_a) * 1e3)
                res.frame_t.append(t_a - t0)
                res.frame_k.append(k)
                next_frame += frame_dt
                if next_frame < now:
                    next_frame = now + frame_dt
                if on_frame is not None:
                    on_frame(i)
                i += 1
            if confirm is not None and (state[rc.CONFIRM] != 0.0) != asking:
                asking = not asking
                confirm(asking)
            if run_events is not None:
                run_events.poll()
            pump()
            rest = (next_frame if render else now + frame_dt) - (clock() - t0)
            time.sleep(min(max(rest, 0.0005), 0.01))
    except BaseException:
        state[rc.STOP] = rc.STOP_WINDOW
        state[rc.GO] = 1.0
        _wait_done(proc, state)
        if drain is not None:
            drain.finish(int(state[rc.K_DONE]))
        if own_worker is not None:
            own_worker.close()
        raise
    _wait_done(proc, state)
    if run_events is not None:  # the event that ended the run
        run_events.poll()
    virtual_joystick.sync()  # a stick unplugged at the last step is unplugged here too
    if loop == "process":
        try:
            outcome = res_r.recv() if res_r.poll(5.0) else None
        except (EOFError, OSError):  # its end of the pipe went with it
            outcome = None
        if outcome is None:
            # the control process died mid-run (killed, out of memory): the run ends
            # here as aborted with the samples it made; the next run gets a new process
            outcome = {"status": "aborted", "priority": "normal",
                       "reason": f"the control process ended (exit code {proc.exitcode}) "
                                 f"after {int(state[rc.K_DONE])} samples; the run is kept "
                                 "as aborted and repeated"}
            proc.close()
        elif own_worker is not None or "error" in outcome:
            proc.close()
    res.n_done = int(state[rc.K_DONE])
    if state[rc.LSL_LAST] != 0.0:
        from experiment.lsl import lsl_clock_result

        res.lsl_clock = lsl_clock_result(state, True)
    if drain is not None:
        drain.finish(res.n_done)
        res.io_error = drain.io_error()
    for i, c in enumerate(rc.CONTROL_COLUMNS):
        ctrl_out[c][:res.n_done] = ctrl[i, :res.n_done]
    if "error" in outcome:
        exc = _outcome_exception(outcome)
        if exc is not None:
            raise exc
        raise ControlLoopError(f"the control loop failed:\n{outcome['error']}")
    res.status, res.reason = outcome["status"], outcome["reason"]
    res.priority = outcome["priority"]
    return res


def _outcome_exception(outcome: dict) -> BaseException | None:
    """The exception a control loop reported: the object itself (thread loop) or its
    pickle (process loop); None when it cannot be rebuilt here."""
    exc = outcome.get("exception_obj")
    if exc is None and "exception" in outcome:
        try:
            exc = pickle.loads(outcome["exception"])
        except Exception:  # an exception type this process cannot import
            exc = None
    return exc if isinstance(exc, BaseException) else None


def _start_failure(loop: str, outcome: dict, conn) -> BaseException:
    if conn is not None and conn.poll(1.0):
        outcome = conn.recv()
    exc = _outcome_exception(outcome)
    if exc is not None:
        return exc
    return ControlLoopError(f"the control {loop} did not start: "
                            f"{outcome.get('error', 'no answer within the start-up timeout')}")


def _wait_done(proc, state: np.ndarray, timeout: float = 10.0) -> None:
    """Until the control loop has ended its run (a thread ends; a worker waits for the
    next run); a worker that does not end in time is ended."""
    if isinstance(proc, threading.Thread):
        proc.join(timeout)
        return
    t_end = time.monotonic() + timeout
    while state[rc.DONE] == 0.0 and proc.is_alive() and time.monotonic() < t_end:
        time.sleep(0.002)
    if state[rc.DONE] == 0.0:
        proc.close()


class ControlWorker:
    """A control process that runs the control loops of several runs in turn.

    Starting one costs about 1 s (2–5 s on a busy 2-core machine: interpreter, numpy,
    SDL, the operator's modules); a session that keeps one for its runs pays it once.
    It takes runs of up to ``n_max`` samples while the SDL virtual joysticks of this
    process are the ones it mirrored at its start (:meth:`usable`); ``run_controlled``
    starts a fresh one otherwise.  ``lsl_signal`` (:func:`experiment.lsl.signal_spec`):
    the process opens the LSL signal outlet at its start, so a recorder sees the stream
    before the first run.  Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, n_max: int, lsl_signal: dict | None = None):
        from experiment import virtual_joystick

        ctx = mp.get_context("spawn")
        self.n_max = int(n_max)
        width = max(self.n_max, 1)
        self._state_buf = ctx.RawArray("d", rc.N_STATE)
        self._cols_buf = ctx.RawArray("d", len(rc.CONTROL_COLUMNS) * width)
        self.state = np.frombuffer(self._state_buf, dtype=np.float64)
        self.ctrl = np.frombuffer(self._cols_buf, dtype=np.float64).reshape(
            len(rc.CONTROL_COLUMNS), width)
        joysticks = virtual_joystick.published()
        self._sticks = set(joysticks)
        jobs_r, self.jobs = ctx.Pipe(duplex=False)
        ev_r, self.events = ctx.Pipe(duplex=False)
        self.results, res_w = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=rc.child_main, name="manctl-control", daemon=True,
                                 args=(self._state_buf, self._cols_buf, jobs_r, ev_r, res_w,
                                       joysticks, lsl_signal))
        self._proc.start()
        for c in (jobs_r, ev_r, res_w):
            c.close()
        self.closed = False

    def is_alive(self) -> bool:
        return not self.closed and self._proc.is_alive()

    @property
    def exitcode(self) -> int | None:
        return self._proc.exitcode

    def usable(self, n: int) -> bool:
        """Whether this worker can run a run of ``n`` samples now."""
        from experiment import virtual_joystick

        return (self.is_alive() and n <= self.n_max
                and set(virtual_joystick.published()) == self._sticks)

    def close(self) -> None:
        """End the process (after its current run, or at once if it does not answer)."""
        if self.closed:
            return
        self.closed = True
        try:
            self.jobs.send_bytes(b"")
        except OSError:
            pass
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(5.0)
        for c in (self.jobs, self.events, self.results):
            c.close()

    def __enter__(self) -> "ControlWorker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def overlay(renderer, surface, text: str) -> None:
    """A warning line over the tracking frame (the Esc confirmation)."""
    f = renderer.font(max(20, renderer.size[1] // 20))
    s = f.render(text, True, (255, 90, 70))
    surface.blit(s, s.get_rect(center=(renderer.size[0] // 2, renderer.size[1] // 8)))
