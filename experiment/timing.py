"""Absolute-schedule step clock: sample k runs at ``t0 + k·T_s``.

Each wait sleeps until shortly before the deadline and spins for the rest, so steps do
not drift (the deadline is computed from ``k``, never accumulated) and none is lost or
doubled: a late step is run late, not skipped, and the next one keeps its own slot.

Timing quality is data: :func:`timing_verdict` checks a run's step statistics against
the protocol's limits (``[timing] max_missed_steps``, ``max_lateness_p99_ms``; see
:class:`hoid.protocol.RunTiming`) and :func:`frame_stats` summarises the frames drawn.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np

from hoid.errors import ParameterError

__all__ = ["StepClock", "realtime_priority", "default_limits", "timing_verdict", "frame_stats"]


def default_limits() -> dict[str, float]:
    """The default timing limits (:meth:`hoid.protocol.RunTiming.limits`)."""
    from hoid.protocol import RunTiming  # not at import: the control process stays lean

    return RunTiming().limits()


def timing_verdict(stats: Mapping[str, Any], limits: Mapping[str, float] | None = None, *,
                   realtime: bool = True) -> dict[str, Any]:
    """Whether a run's control-step timing meets the protocol's limits.

    Parameters
    ----------
    stats : mapping
        :func:`experiment.runfile.timing_stats` of the run (``missed_steps``,
        ``doubled_steps``, ``lateness_p99_ms``).
    limits : mapping, optional
        ``max_missed_steps`` (slots without their step, and steps beyond the first in a
        slot, each at most this) and ``max_lateness_p99_ms``; default
        :func:`default_limits`.
    realtime : bool
        False for fast-mode runs, which have no schedule: always ok.

    Returns
    -------
    dict
        ``{"ok": bool, "reasons": [str, ...], "limits": {...}}`` -- the run metadata key
        ``timing_verdict``.
    """
    lim = {**default_limits(), **dict(limits or {})}
    reasons: list[str] = []
    if realtime:
        m = int(lim["max_missed_steps"])
        missed, doubled = int(stats.get("missed_steps", 0)), int(stats.get("doubled_steps", 0))
        if missed > m:
            reasons.append(f"{missed} missed control steps (limit {m})")
        if doubled > m:
            reasons.append(f"{doubled} doubled control steps (limit {m})")
        p99 = float(stats.get("lateness_p99_ms", 0.0))
        if not p99 <= float(lim["max_lateness_p99_ms"]):
            reasons.append(f"step lateness p99 {p99:.2f} ms (limit {lim['max_lateness_p99_ms']:g} ms)")
    return {"ok": not reasons, "reasons": reasons, "limits": lim}


def frame_stats(frame_t: np.ndarray, frame_ms: np.ndarray, duration: float,
                refresh_hz: float | None = None) -> dict[str, Any]:
    """Frames of a run (:func:`experiment.runfile.quality.frame_stats`, the one place)."""
    from experiment.runfile.quality import frame_stats as _frame_stats

    return _frame_stats(frame_t, frame_ms, duration, refresh_hz)


class realtime_priority:
    """Context manager: real-time priority for the control loop while a run lasts.

    ``with realtime_priority(True) as granted:`` -- ``granted`` is a short string for
    the run metadata: ``"fifo"`` (Linux: SCHED_FIFO for the calling thread, needs rtprio
    rights), ``"high-priority-class"`` (Windows: ``HIGH_PRIORITY_CLASS`` for the control
    process, which runs nothing else; ``REALTIME_PRIORITY_CLASS`` is not used because it
    can starve the system's input and display threads), ``"nice -10"`` (macOS and other
    POSIX systems without SCHED_FIFO: a raised nice level, needs root), ``"normal"`` (not
    asked) or ``"normal (...)"`` with the reason when the system refused. The previous
    setting is restored on exit.
    """

    def __init__(self, wanted: bool, level: int = 10):
        self.wanted = wanted
        self.level = level
        self._restore: Callable[[], None] | None = None

    def __enter__(self) -> str:
        import os

        if not self.wanted:
            return "normal"
        if hasattr(os, "sched_setscheduler"):
            try:
                old = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.level))
                self._restore = lambda: os.sched_setscheduler(0, *old)
                return "fifo"
            except OSError as exc:
                return f"normal (fifo refused: {exc})"
        try:
            import psutil
        except ImportError as exc:
            return f"normal (priority refused: {exc})"
        try:
            proc = psutil.Process()
            old_nice = proc.nice()
            if os.name == "nt":
                proc.nice(psutil.HIGH_PRIORITY_CLASS)
                granted = "high-priority-class"
            else:
                proc.nice(-10)
                granted = "nice -10"
            self._restore = lambda: proc.nice(old_nice)
            return granted
        except (OSError, psutil.Error) as exc:
            return f"normal (priority refused: {exc})"

    def __exit__(self, *exc) -> None:
        if self._restore is not None:
            try:
                self._restore()
            except Exception:  # noqa: BLE001 -- restoring is best effort at the end of a run
                pass
            self._restore = None


class StepClock:
    """Clock of a run's control steps.

    Parameters
    ----------
    fs : float
        Sample rate, Hz (100 Hz default in the protocols).
    spin_s : float
        The last part of each wait, s, spent spinning on the clock instead of sleeping
        (``time.sleep`` wakes up tens to hundreds of microseconds late on Linux).
    realtime : bool
        False for fast mode: :meth:`wait` returns at once and reports the nominal time.
    clock : callable
        Monotonic clock in seconds (``time.perf_counter``).
    """

    def __init__(self, fs: float, *, spin_s: float = 0.0005, realtime: bool = True,
                 clock: Callable[[], float] = time.perf_counter):
        if not fs > 0:
            raise ParameterError(f"sample rate fs={fs!r} Hz must be > 0")
        if not 0 <= spin_s < 1.0 / fs:
            raise ParameterError(f"spin_s={spin_s!r} s must be in [0, {1.0 / fs:g}) s")
        self.fs = float(fs)
        self.dt = 1.0 / self.fs
        self.spin_s = float(spin_s)
        self.realtime = bool(realtime)
        self._clock = clock
        self.t0 = 0.0
        self.t0_unix = 0.0

    def start(self, delay: float = 0.0) -> float:
        """Set ``t0`` to now + ``delay`` (s); returns ``t0`` on the monotonic clock."""
        self.t0_unix = time.time() + delay
        self.t0 = self._clock() + delay
        return self.t0

    def deadline(self, k: int) -> float:
        """Monotonic time of sample ``k``."""
        return self.t0 + k * self.dt

    def remaining(self, k: int) -> float:
        """Seconds until sample ``k`` (negative when it is already due)."""
        return self.deadline(k) - self._clock()

    def now(self) -> float:
        """Seconds since ``t0``."""
        return self._clock() - self.t0

    def wait(self, k: int) -> tuple[float, float]:
        """Wait for sample ``k``; return ``(t_wall, lateness)`` in s since ``t0``.

        In fast mode returns ``(k·T_s, 0.0)`` immediately.
        """
        if not self.realtime:
            return k * self.dt, 0.0
        clock = self._clock
        target = self.t0 + k * self.dt
        rest = target - clock() - self.spin_s
        if rest > 0:
            time.sleep(rest)
        now = clock()
        while now < target:
            now = clock()
        return now - self.t0, now - target
