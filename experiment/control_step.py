"""One control step of a tracking run: the arithmetic every loop runs, in one place.

Per step k: the operator sees ``x_k⁻ = C s_k + D v_{k−1}`` (= ``x_k`` for strictly
proper plants) and the preview ``f_t[k … k + τ_p·fs]`` and sets ``u_k``; the plant is
stepped with ``v_k = u_k + f_d_k`` (exact ZOH, :class:`experiment.plant.PlantStepper`)
giving ``x_k``; ``e_k = f_t_k − x_k``; the row is written to the run's columns and
``K_DONE`` is advanced, which hands it to the journal writer
(:class:`experiment.journal_writer.JournalWriter`).  Events seen between steps are
handled by :meth:`ControlStep.events`: Esc asks for confirmation (Y/Enter ends the run
as ``aborted``, N/Esc continues), window close ends it as ``aborted``, a lost input
device as ``invalid``.  The Esc, its answer and a lost device are also noted as *run
events* (:data:`RUN_EVENTS`: the step ``k`` they apply from and, with LSL, the
``local_clock()`` read when they were handled) in a small ring in the shared state,
which the window side reads with :class:`RunEvents` and records in the manifest (and so
as LSL markers) while the run goes on: nothing in the step waits for it.

The control process, the control thread (:func:`experiment.realtime_control.control_loop`)
and the single-thread loop (:mod:`experiment.runloop`) all call :class:`ControlStep`, so
every loop records the same samples bit for bit and a replay
(:mod:`experiment.replay`) reproduces ``x`` exactly.

Shared state of a run (a float64 array of :data:`N_STATE`; indices below): the window
side sets ``T0``/``T0_UNIX`` and ``GO``; the control loop publishes ``READY``,
``K_DONE``, ``CONFIRM`` (Esc confirmation shown) and ``DONE``, and obeys ``STOP``
(:data:`STOP_IO`: the journal could not be written; :data:`STOP_WINDOW`: the window
process failed); with an LSL signal outlet, ``LSL_FIRST``/``LSL_LAST`` hold
``local_clock()`` at the first and last step (:mod:`experiment.lsl`); ``EV_N`` counts
the run events noted so far, the ``j``-th in the three numbers (code, k, LSL time or
NaN) at ``EV_RING + 3 * (j % EV_SLOTS)``.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np

from experiment.plant import PlantStepper

__all__ = ["ControlStep", "StopRun", "CONTROL_COLUMNS", "N_STATE", "READY", "GO", "T0",
           "T0_UNIX", "K_DONE", "CONFIRM", "DONE", "STOP", "STOP_IO", "STOP_WINDOW",
           "LSL_FIRST", "LSL_LAST", "EV_N", "EV_RING", "EV_SLOTS", "RUN_EVENTS", "RunEvents"]

READY, GO, T0, T0_UNIX, K_DONE, CONFIRM, DONE, STOP, LSL_FIRST, LSL_LAST, EV_N = range(11)
#: run events the ring holds between two reads of the window side (which reads it every
#: frame, at most 10 ms apart; a key press is one event)
EV_SLOTS = 16
EV_RING = 11
N_STATE = EV_RING + 3 * EV_SLOTS
STOP_IO, STOP_WINDOW = 1.0, 2.0
_STOP_REASONS = {STOP_IO: "the run's journal could not be written",
                 STOP_WINDOW: "stopped by the window process"}
#: columns written by the control step, in the order of the shared block's rows
CONTROL_COLUMNS = ("u", "x", "e", "raw", "t_wall", "lateness")
_EV_ESC, _EV_CONTINUE, _EV_END, _EV_LOST = 1.0, 2.0, 3.0, 4.0
#: run events by code: the manifest event (and LSL marker) and its fixed fields
RUN_EVENTS: dict[float, tuple[str, dict[str, str]]] = {
    _EV_ESC: ("esc pressed", {}),
    _EV_CONTINUE: ("esc answered", {"answer": "continue"}),
    _EV_END: ("esc answered", {"answer": "end the run"}),
    _EV_LOST: ("joystick lost", {}),
}


class StopRun(Exception):
    """The run ends before its last step: ``status`` (``aborted``, ``invalid``,
    ``orphaned``) and the ``reason`` recorded in the run file."""

    def __init__(self, status: str, reason: str):
        super().__init__(status, reason)
        self.status, self.reason = status, reason


class _Keys:
    """pygame's event and key codes, looked up once at the first event (fast runs
    without a display never import pygame)."""

    def __init__(self) -> None:
        import pygame as pg

        self.yes = {pg.K_y, pg.K_RETURN, pg.K_KP_ENTER}
        self.no = {pg.K_n, pg.K_ESCAPE}
        self.esc, self.keydown, self.quit = pg.K_ESCAPE, pg.KEYDOWN, pg.QUIT


class ControlStep:
    """The control step of one run.

    Parameters
    ----------
    plant : hoid.models.plants.ControlledElement
        The controlled element, stepped with exact ZOH at ``fs``.
    fs : float
        Sample rate, Hz.
    device : experiment.inputs.InputDevice
        The operator (``start_run`` already called).
    ft, fd : numpy.ndarray
        Target over the run plus ``n_prev`` samples of preview beyond its end, and the
        plant-input disturbance over the run (inch).
    n_prev : int
        Preview samples shown ahead of the current one (τ_p·fs).
    cols : sequence of numpy.ndarray
        The arrays of :data:`CONTROL_COLUMNS`, in that order, each of the run's length.
    state : numpy.ndarray
        The run's shared state (module docstring).
    signal : callable, optional
        Called with ``(k, t_wall, f_t, f_d, x, u, e)`` after the step's row is stored
        (:class:`experiment.lsl.SignalPusher`).
    event_clock : callable, optional
        The clock (s) read when a run event is handled (``pylsl.local_clock`` with LSL);
        without it the events have their step index only.
    """

    def __init__(self, plant: Any, fs: float, device: Any, ft: np.ndarray, fd: np.ndarray,
                 n_prev: int, cols: Sequence[np.ndarray], state: np.ndarray,
                 signal: Callable[..., None] | None = None,
                 event_clock: Callable[[], float] | None = None):
        stepper = PlantStepper(plant, fs)
        self._peek, self._step = stepper.peek, stepper.step
        self._read, self._handle = device.read, device.handle_event
        self._ft, self._fd, self._n_prev = ft, fd, n_prev
        self._c_u, self._c_x, self._c_e, self._c_raw, self._c_w, self._c_l = cols
        self._state = state
        self._signal = signal
        self._event_clock = event_clock
        self._keys: _Keys | None = None
        #: the Esc confirmation is being asked
        self.confirming = False

    def check_stop(self) -> None:
        """End the run (``aborted``) when the window side or the journal writer set ``STOP``."""
        why = self._state[STOP]
        if why != 0.0:
            raise StopRun("aborted", _STOP_REASONS.get(why, "stopped"))

    def events(self, events: list) -> None:
        """Handle the events seen since the last step (module docstring); raises
        :class:`StopRun` when one ends the run."""
        if not events:
            return
        keys = self._keys or self._load_keys()
        handle = self._handle
        for ev in events:
            if handle(ev) == "lost":
                self._note(_EV_LOST)
                raise StopRun("invalid", "input device removed during the run")
            if ev.type == keys.keydown:
                if self.confirming:
                    if ev.key in keys.yes:
                        self._note(_EV_END)
                        raise StopRun("aborted", "ended with Esc by the researcher")
                    if ev.key in keys.no:
                        self._note(_EV_CONTINUE)
                        self._confirm(False)
                elif ev.key == keys.esc:
                    self._note(_EV_ESC)
                    self._confirm(True)
            elif ev.type == keys.quit:
                raise StopRun("aborted", "window closed")

    def __call__(self, k: int, t_wall: float, late: float) -> float:
        """Step ``k`` at wall time ``t_wall`` (s since t0), ``late`` s after its slot;
        returns ``x_k`` (inch)."""
        ft = self._ft
        u, raw = self._read(ft[k:k + self._n_prev + 1], self._peek())
        x = self._step(u + self._fd[k])
        self._c_u[k] = u
        self._c_x[k] = x
        e = self._c_e[k] = ft[k] - x
        self._c_raw[k] = raw
        self._c_w[k] = t_wall
        self._c_l[k] = late
        self._state[K_DONE] = k + 1
        if self._signal is not None:  # after the hand-off: the row is never held up
            self._signal(k, t_wall, ft[k], self._fd[k], x, u, e)
        return x

    def _load_keys(self) -> _Keys:
        self._keys = _Keys()
        return self._keys

    def _confirm(self, asking: bool) -> None:
        self.confirming = asking
        self._state[CONFIRM] = 1.0 if asking else 0.0

    def _note(self, code: float) -> None:
        """Note a run event in the ring; the count is advanced last, so the window side
        never reads a half-written entry."""
        st = self._state
        n = int(st[EV_N])
        i = EV_RING + 3 * (n % EV_SLOTS)
        st[i + 1] = st[K_DONE]  # the step the event applies from (it is handled before it)
        st[i + 2] = self._event_clock() if self._event_clock is not None else math.nan
        st[i] = code
        st[EV_N] = n + 1


class RunEvents:
    """The window side's reader of the run events a control step notes in the shared
    state (module docstring).

    Parameters
    ----------
    state : numpy.ndarray
        The run's shared state.
    emit : callable
        Called once per event, in order, with ``{"what", "k", "lsl_time", ...}``
        (:data:`RUN_EVENTS`; ``lsl_time`` None without an event clock); more than
        :data:`EV_SLOTS` events between two reads give one ``run events lost`` with
        their ``count`` first.
    """

    def __init__(self, state: np.ndarray, emit: Callable[[dict[str, Any]], None]):
        self._state, self._emit, self.seen = state, emit, 0

    def poll(self) -> None:
        """Emit the events noted since the last call."""
        st = self._state
        n = int(st[EV_N])
        if n == self.seen:
            return
        lost = max(0, n - self.seen - EV_SLOTS)
        if lost:
            self._emit({"what": "run events lost", "count": lost})
        for j in range(self.seen + lost, n):
            i = EV_RING + 3 * (j % EV_SLOTS)
            what, fields = RUN_EVENTS[float(st[i])]
            t = float(st[i + 2])
            self._emit({"what": what, "k": int(st[i + 1]),
                        "lsl_time": None if math.isnan(t) else t, **fields})
        self.seen = n

