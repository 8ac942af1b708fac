"""The researcher's live console and the session log.

What the researcher's terminal shows while a session runs:

* during each real-time run, one live status line (tqdm, redrawn about twice a second):
  run, condition, phase, elapsed / remaining s, RMS error so far (inch), missed control
  steps so far;
* after each run one line: status, missed steps, step lateness p99, frames/s, the
  score (RMS error over the measurement part) and whether it counts for training or
  was repeated -- and, when a condition ends, which runs became its measurement runs;
* every session event (:meth:`experiment.manifest_writer.Manifest.listen`): breaks,
  the training→measurement switch, decisions, the pre-flight check, stops.

Every line printed for the researcher is also appended, time-stamped (UTC), to the
session log ``DATA_DIR/<subject>/session.log`` beside the manifest.  Lines written
before the subject's folder exists are kept and written once it does.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hoid.provenance import utc_now

__all__ = ["SessionLog", "LiveStatus", "run_line", "event_line", "LOG_NAME"]

#: the session log's file name, beside the manifest
LOG_NAME = "session.log"


class SessionLog:
    """``log`` for the researcher, teed to ``path`` (UTC time-stamped lines).

    Call it like ``print`` with one line.  The file is opened (appending) once its
    folder exists; earlier lines wait in memory.
    """

    def __init__(self, log: Callable[[str], None], path: Path):
        self._log = log
        self.path = Path(path)
        self._pending: list[str] = []
        self._file = None

    def __call__(self, line: str) -> None:
        self._log(line)
        self.write(line)

    def write(self, line: str) -> None:
        """Only to the file (e.g. the last state of the live status line)."""
        self._pending.append(f"{utc_now()}  {line}\n")
        if self._file is None and self.path.parent.is_dir():
            try:
                self._file = open(self.path, "a", encoding="utf-8")
            except OSError:  # a log that cannot be written never stops the session
                self._pending = self._pending[-1000:]
                return
        if self._file is not None:
            try:
                self._file.write("".join(self._pending))
                self._file.flush()
            except OSError:
                pass
            self._pending = []

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class LiveStatus:
    """The live status line of one real-time run (a tqdm bar on stderr).

    ``update(k_done, ctrl)`` is the ``on_progress`` of
    :func:`experiment.runloop.execute_run`: ``ctrl`` rows are the control columns
    (``u, x, e, raw, t_wall, lateness``).
    """

    def __init__(self, label: str, duration_s: float, fs: float, *, enabled: bool = True,
                 stream: Any = None):
        from tqdm import tqdm

        self.fs, self.duration = float(fs), float(duration_s)
        self.label = label
        self.text = ""
        self._bar = tqdm(total=round(self.duration, 1), desc=label, unit="s", leave=False,
                         file=stream or sys.stderr, disable=not enabled, dynamic_ncols=True,
                         bar_format="{desc} {n:.0f}/{total:.0f} s |{bar:20}| {postfix}")

    def update(self, k_done: int, ctrl: np.ndarray) -> None:
        from experiment import runfile as rf

        k = int(k_done)
        if k <= 0:
            return
        e = np.asarray(ctrl[2, :k])
        t = rf.timing_stats(ctrl[5, :k], self.fs, ctrl[4, :k])
        elapsed = k / self.fs
        self.text = (f"elapsed {elapsed:.0f} s, remaining {max(self.duration - elapsed, 0):.0f} s, "
                     f"RMS error {float(np.sqrt(np.mean(e ** 2))):.3f} in, "
                     f"missed steps {t['missed_steps']}")
        self._bar.n = round(min(elapsed, self.duration), 1)
        self._bar.set_postfix_str(self.text, refresh=True)

    def close(self) -> str:
        """Remove the line; returns its last text (for the log file)."""
        self._bar.close()
        return self.text


def run_line(idx: int, condition: str, phase: str, out, counts: str) -> str:
    """The line after a run: status, missed, p99, frames/s, score, what it counts as."""
    t = out.timing or {}
    if t.get("mode") == "fast":
        timing = "timing n/a (fast mode)"
    else:
        fps = t.get("frames_per_s")
        timing = (f"missed {t.get('missed_steps', '?')}, p99 "
                  f"{float(t.get('lateness_p99_ms') or 0.0):.2f} ms, "
                  + (f"{fps:.0f} frames/s" if t.get("frames") else "no frames"))
    score = "-" if out.rms_e is None else f"{out.rms_e:.3f} in"
    return (f"run {idx:3d} {condition:>10s} {phase:15s} {out.status:9s} {timing}, "
            f"score {score}: {counts}")


def event_line(ev: dict[str, Any]) -> str | None:
    """The researcher's line for a session event (None: shown elsewhere)."""
    what = ev.get("what")
    if what == "condition done":
        runs = ", ".join(str(i) for i in ev.get("measurement_runs") or [])
        return (f"condition {ev.get('condition')} done ({ev.get('decision')}): runs {runs} "
                f"are its measurement runs (training -> measurement)")
    if what == "break":
        return (f"break after {ev.get('after_condition')}: {ev.get('taken_s')} s of "
                f"{ev.get('planned_s')} s planned ({ev.get('ended')})")
    if what == "continue training":
        return f"condition {ev.get('condition')}: training continues until run {ev.get('until')}"
    if what == "timing repeats":
        return (f"condition {ev.get('condition')}: {ev.get('repeats')} timing repeats; "
                f"researcher chose: {ev.get('choice')}")
    return None
