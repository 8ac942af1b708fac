"""The 100 Hz control loop of a real-time run, as it runs in its own process (or thread).

Per step k: wait for slot k on the absolute schedule; take the input events forwarded
from the window (keys, mouse, window close) and, in a control process, the process's own
SDL events (joystick hot-plug); run the control step
(:class:`experiment.control_step.ControlStep`, the same one the single-thread loop runs,
so replays stay bit-exact), which puts the row into shared memory (the hand-off to the
journal writer, which is not in this loop) and advances ``K_DONE``.

The shared state's layout and what each side sets are in :mod:`experiment.control_step`.
"""

from __future__ import annotations

import gc
import os
import pickle
import signal
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from experiment.control_step import (CONFIRM, CONTROL_COLUMNS, DONE, GO, K_DONE, LSL_FIRST,
                                     LSL_LAST, N_STATE, READY, STOP, STOP_IO, STOP_WINDOW, T0,
                                     T0_UNIX, ControlStep, StopRun)
from experiment.timing import StepClock, realtime_priority

# the shared state's names are re-exported: the window side reads them from here
__all__ = ["ControlPlan", "control_loop", "child_main", "CONTROL_COLUMNS", "N_STATE", "READY",
           "GO", "T0", "T0_UNIX", "K_DONE", "CONFIRM", "DONE", "STOP", "STOP_IO", "STOP_WINDOW",
           "LSL_FIRST", "LSL_LAST"]

_GO_TIMEOUT_S = 120.0


@dataclass
class ControlPlan:
    """Everything the control loop needs; pickled into the control process.

    ``device`` has had its ``start_run``; ``on_step`` (tests, demos) is called with k after
    each step inside the loop, so in a control process it must be picklable by
    cloudpickle (closures are).
    """

    n: int
    fs: float
    n_prev: int
    ft: np.ndarray
    fd: np.ndarray
    plant: Any
    device: Any
    spin_s: float
    priority: str
    on_step: Callable[[int], None] | None = None
    #: the LSL signal outlet to push each step to (:func:`experiment.lsl.signal_spec`)
    lsl_signal: dict[str, Any] | None = None


def control_loop(plan: ControlPlan, state: np.ndarray, cols: np.ndarray, *,
                 forwarded: Callable[[], list], pump: Callable[[], list] | None = None,
                 sync: Callable[[], None] | None = None,
                 parent_gone: Callable[[], bool] | None = None) -> tuple[str, str | None, str]:
    """Run the steps; return ``(status, reason, priority granted)``.

    ``state``/``cols``: the shared arrays (module docstring; ``cols`` is
    ``(len(CONTROL_COLUMNS), n)``).  ``forwarded()`` returns the window's events,
    ``pump()`` this process's own SDL events, ``sync()`` updates mirrored virtual
    joysticks, ``parent_gone()`` tells whether the window process died (then the loop
    ends at once and writes nothing more).
    """
    n = plan.n
    signal = None
    if plan.lsl_signal is not None:
        from experiment.lsl import signal_pusher

        signal = signal_pusher(plan.lsl_signal, state)
    step = ControlStep(plan.plant, plan.fs, plan.device, plan.ft, plan.fd, plan.n_prev, cols,
                       state, signal, event_clock=None if signal is None else signal.clock)
    clock = StepClock(plan.fs, spin_s=plan.spin_s)
    on_step = plan.on_step
    status, reason = "complete", None
    state[READY] = 1.0
    t_end = time.monotonic() + _GO_TIMEOUT_S
    while state[GO] == 0.0:
        if (parent_gone is not None and parent_gone()) or time.monotonic() > t_end:
            return "aborted", "the window process did not start the run", "normal"
        time.sleep(0.001)
    clock.t0, clock.t0_unix = float(state[T0]), float(state[T0_UNIX])
    gc_was_enabled = gc.isenabled()
    gc.disable()  # no collector pauses inside the control loop
    prio = realtime_priority(plan.priority == "fifo")
    granted = prio.__enter__()
    try:
        if not getattr(plan.device, "connected", True):
            raise StopRun("invalid", "input device not available in the control loop at the "
                                     "start of the run")
        for k in range(n):
            t_wall, late = clock.wait(k)
            step.check_stop()
            if parent_gone is not None and parent_gone():
                raise StopRun("orphaned", "the window process ended")
            if sync is not None:
                sync()
            events = forwarded()
            if pump is not None:
                events += pump()
            step.events(events)
            step(k, t_wall, late)
            if on_step is not None:
                on_step(k)
    except StopRun as st:
        status, reason = st.status, st.reason
    finally:
        prio.__exit__(None, None, None)
        if gc_was_enabled:
            gc.enable()
    return status, reason, granted


class _Terminated(Exception):
    pass


def _on_sigterm(signum, frame):  # the control process alone was asked to stop
    raise _Terminated()


def child_main(state_buf, cols_buf, jobs, events, result, joysticks, lsl_signal=None) -> None:
    """Entry point of a control process (``spawn`` start method).

    Sets up once -- its own SDL (dummy video, for the event pump; joystick subsystem),
    mirrors of the window process's virtual joysticks -- then runs one control loop per
    job received on ``jobs`` (a pickled :class:`ControlPlan`; empty bytes end it).  It
    ignores Ctrl-C, which the window process handles for the whole run, and ends when
    the window process is gone.  ``lsl_signal``: open this LSL signal outlet now
    (:func:`experiment.lsl.signal_spec`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):  # a closed terminal stops the session, in the window process
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    os.environ["SDL_AUDIODRIVER"] = "dummy"
    os.environ["SDL_NO_SIGNAL_HANDLERS"] = "1"
    os.environ["SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS"] = "1"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    state = np.frombuffer(state_buf, dtype=np.float64)
    if os.name == "posix":
        ppid = os.getppid()

        def parent_gone() -> bool:
            return os.getppid() != ppid
    else:  # pragma: no cover - Windows
        import multiprocessing as mp

        parent = mp.parent_process()

        def parent_gone() -> bool:
            return parent is not None and not parent.is_alive()

    try:
        import pygame

        pygame.display.init()
        pygame.joystick.init()
        from experiment import virtual_joystick

        virtual_joystick.mirror(joysticks)
        # the operator's modules load before the first job arrives
        import experiment.inputs  # noqa: F401
        import hoid.simulate  # noqa: F401
        if lsl_signal is not None:
            from experiment.lsl import open_signal_outlet

            open_signal_outlet(lsl_signal)
    except BaseException as exc:
        _send(result, _error(exc))
        return
    Event = pygame.event.Event

    def forwarded() -> list:
        evs = []
        while events.poll():
            typ, attrs = events.recv()
            evs.append(Event(typ, attrs))
        return evs

    while True:
        try:
            while not jobs.poll(0.2):
                if parent_gone():
                    return
            data = jobs.recv_bytes()
        except (EOFError, OSError, _Terminated):
            return
        if not data:
            if lsl_signal is not None:  # the session ended: let a recorder take the last steps
                from experiment.lsl import close_outlets

                close_outlets()
            return
        stop = False
        try:
            plan: ControlPlan = pickle.loads(data)
            # rows of the worker's full width (its n_max); this run uses the first n
            cols = np.frombuffer(cols_buf, dtype=np.float64).reshape(
                len(CONTROL_COLUMNS), -1)[:, :plan.n]
            forwarded()  # what came after the previous run is not for this one
            pygame.event.get()
            status, reason, granted = control_loop(
                plan, state, cols, forwarded=forwarded, pump=pygame.event.get,
                sync=virtual_joystick.sync, parent_gone=parent_gone)
            out = {"status": status, "reason": reason, "priority": granted}
        except _Terminated:
            out = {"status": "aborted", "reason": "control process terminated (SIGTERM)",
                   "priority": "normal"}
            stop = True
        except BaseException as exc:
            out = _error(exc)
            stop = True
        finally:
            state[DONE] = 1.0
        if not _send(result, out) or stop:
            return


def _error(exc: BaseException) -> dict[str, Any]:
    out: dict[str, Any] = {"error": "".join(traceback.format_exception(exc))}
    try:
        out["exception"] = pickle.dumps(exc)
    except Exception:
        pass
    return out


def _send(conn, out: dict[str, Any]) -> bool:
    try:
        conn.send(out)
        return True
    except (OSError, EOFError):  # the window process is gone: nothing to report to
        return False
