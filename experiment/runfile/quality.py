"""Frame statistics and the set-up's own delays of a real-time run, from what the run
file records (docs/run-format.md, ``timing``).

* :func:`frame_stats` -- frames drawn, frames per second, drawing time, frame interval
  p99 and frames skipped against the display's refresh rate;
* :func:`display_delay` -- from each control step to the end of the first frame that
  shows it (or a later step): how long the subject waits, at most, to see what a step
  computed.  Measured up to the return of the window-surface update (the "flip"); the
  scan-out of the display and the monitor's own processing come on top and are what a
  photodiode check adds (docs/experiment.md, "The set-up's own delay").
* :func:`input_age` -- from an input event (a key, a mouse move: its time in the window
  process) to the first control step that applied it.

All times in ms.  Nothing here imports pygame, so analysis can recompute them from a
run file.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["frame_stats", "display_delay", "input_age", "FRAME_KEYS", "DELAY_KEYS"]

#: the frame keys of a run's ``timing`` metadata
FRAME_KEYS = ("frames", "frames_per_s", "frame_ms_p50", "frame_ms_p99", "frame_interval_ms_p99",
              "frames_skipped")
#: the delay keys of a run's ``timing`` metadata
DELAY_KEYS = ("display_delay_ms_p50", "display_delay_ms_p99", "input_age_ms_p50",
              "input_age_ms_p99", "input_events")


def frame_stats(frame_t: np.ndarray, frame_ms: np.ndarray, duration: float,
                refresh_hz: float | None = None) -> dict[str, Any]:
    """Frames of a run.

    Parameters
    ----------
    frame_t : ndarray
        Start of each frame, s since the run's t0.
    frame_ms : ndarray
        Time to draw and show each frame, ms.
    duration : float
        Run length, s.
    refresh_hz : float, optional
        The display's refresh rate, Hz: frames skipped are counted against it.

    Returns
    -------
    dict
        ``frames``, ``frames_per_s``, ``frame_ms_p50``/``p99`` (time to draw and show one
        frame, ms), ``frame_interval_ms_p99`` (ms between frame starts: how stale the
        picture can get) and ``frames_skipped`` (refresh periods in which no new frame
        started: ``Σ max(0, round(Δt·f_r) − 1)`` over the frame intervals; None without
        ``refresh_hz``).
    """
    t = np.asarray(frame_t, dtype=float)
    ms = np.asarray(frame_ms, dtype=float)
    out: dict[str, Any] = {"frames": int(t.size),
                           "frames_per_s": float(t.size / duration) if duration > 0 else 0.0,
                           "frame_ms_p50": None, "frame_ms_p99": None,
                           "frame_interval_ms_p99": None, "frames_skipped": None}
    if t.size:
        out["frame_ms_p50"] = float(np.percentile(ms, 50))
        out["frame_ms_p99"] = float(np.percentile(ms, 99))
    if t.size > 1:
        dt = np.diff(t)
        out["frame_interval_ms_p99"] = float(np.percentile(dt * 1e3, 99))
        if refresh_hz:
            out["frames_skipped"] = int(np.sum(np.maximum(np.round(dt * refresh_hz) - 1, 0)))
    elif refresh_hz:
        out["frames_skipped"] = 0
    return out


def display_delay(frame_t: np.ndarray, frame_k: np.ndarray, frame_ms: np.ndarray,
                  t_wall: np.ndarray) -> dict[str, Any]:
    """Delay from each control step to the end of the first frame showing it, ms.

    Step ``k`` started at ``t_wall[k]`` (s since t0); frame ``i`` drew step ``k_i`` and
    its surface update returned at ``t_i + ms_i``.  The first frame that shows step
    ``k`` is the first with ``k_i ≥ k`` (a later frame shows the plant at or after that
    step).  Steps after the last frame are not counted.

    Returns ``display_delay_ms_p50``, ``display_delay_ms_p99`` (None without frames).
    """
    t = np.asarray(frame_t, dtype=float)
    k = np.asarray(frame_k, dtype=np.int64)
    shown = t + np.asarray(frame_ms, dtype=float) / 1e3
    tw = np.asarray(t_wall, dtype=float)
    out: dict[str, Any] = {"display_delay_ms_p50": None, "display_delay_ms_p99": None}
    if not t.size or not tw.size:
        return out
    # frames in drawing order; the step index they show never decreases
    kk = np.maximum.accumulate(k)
    steps = np.arange(min(tw.size, int(kk[-1]) + 1))
    j = np.searchsorted(kk, steps, side="left")
    d = (shown[j] - tw[steps]) * 1e3
    out["display_delay_ms_p50"] = float(np.percentile(d, 50))
    out["display_delay_ms_p99"] = float(np.percentile(d, 99))
    return out


def input_age(event_t: np.ndarray, t_wall: np.ndarray) -> dict[str, Any]:
    """Age of each input event when the first control step after it ran, ms.

    ``event_t``: when each event was read in the window process (s since t0, the same
    monotonic clock as ``t_wall``).  An event is applied by the first step that starts
    after it.  Returns ``input_age_ms_p50``, ``input_age_ms_p99`` and ``input_events``
    (None where no event came: a virtual operator or a joystick read by the control
    process itself at each step, whose age is the stick's own sampling).
    """
    ev = np.sort(np.asarray(event_t, dtype=float))
    tw = np.asarray(t_wall, dtype=float)
    out: dict[str, Any] = {"input_age_ms_p50": None, "input_age_ms_p99": None,
                           "input_events": int(ev.size)}
    if not ev.size or not tw.size:
        return out
    i = np.searchsorted(tw, ev, side="right")
    ok = i < tw.size
    if not ok.any():
        return out
    age = (tw[i[ok]] - ev[ok]) * 1e3
    out["input_age_ms_p50"] = float(np.percentile(age, 50))
    out["input_age_ms_p99"] = float(np.percentile(age, 99))
    return out


def quality_of(meta: Mapping[str, Any]) -> dict[str, Any]:
    """The frame and delay keys of a run's ``timing`` (None where not recorded)."""
    t = meta.get("timing") or {}
    return {k: t.get(k) for k in FRAME_KEYS + DELAY_KEYS}
