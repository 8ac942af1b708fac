"""Is this PC ready to hold the 100 Hz control loop?  Verdicts and the likely fix.

Two checks share this module:

* ``python -m experiment bench`` ends with :func:`readiness` -- ``READY`` or
  ``NOT READY: <reason>`` -- and exits with :data:`hoid.exitcodes.ExitCode.TIMING`
  when the timing target was not met;
* a session, before its first real-time run (and after a resume), runs
  :func:`probe`: a short run of the real loop on the subject's display (the control
  process, the drawing, the virtual operator; nothing recorded) whose verdict goes to
  the researcher's console with :func:`advice`, and to the manifest.

The target is the protocol's timing limits (``[timing] max_missed_steps``,
``max_lateness_p99_ms``; :func:`experiment.timing.timing_verdict`) plus frames drawn at
:data:`MIN_FRAMES_PER_S` or more where the display is drawn.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

__all__ = ["MIN_FRAMES_PER_S", "PROBE_S", "Check", "judge", "readiness", "advice", "probe"]

#: frames per second a display must reach (the preview scrolls visibly below ~30/s)
MIN_FRAMES_PER_S = 30.0
#: length of the session's pre-flight probe, s (at most 10 s before the first run)
PROBE_S = 6.0


@dataclass
class Check:
    """One timing check's verdict: ``ok``, the reasons when not, the statistics."""

    ok: bool
    reasons: list[str]
    timing: dict[str, Any]
    limits: dict[str, float]
    duration_s: float = 0.0
    advice: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """One line for the researcher: the numbers and the priority granted."""
        t = self.timing
        fps = t.get("frames_per_s")
        fr = (f", {fps:.0f} frames/s" if t.get("frames") else ", no frames drawn")
        return (f"{t.get('missed_steps', 0)} missed of {t.get('steps', 0)} steps, "
                f"p99 {float(t.get('lateness_p99_ms') or 0.0):.2f} ms"
                f"{fr}, priority {t.get('priority', '?')}")

    def record(self) -> dict[str, Any]:
        """The manifest's record of the check (JSON)."""
        keys = ("steps", "missed_steps", "doubled_steps", "lateness_p50_ms", "lateness_p99_ms",
                "lateness_max_ms", "frames", "frames_per_s", "frame_interval_ms_p99",
                "priority", "loop")
        return {"ok": self.ok, "reasons": list(self.reasons), "limits": dict(self.limits),
                "duration_s": round(self.duration_s, 2),
                "timing": {k: self.timing.get(k) for k in keys if k in self.timing},
                "advice": list(self.advice)}


def judge(timing: Mapping[str, Any], limits: Mapping[str, float] | None = None, *,
          rendered: bool = True) -> Check:
    """The verdict on one real-time run's ``timing`` statistics (run metadata ``timing``).

    ``rendered``: the display was drawn, so its frame rate counts.
    """
    from experiment.timing import timing_verdict

    v = timing_verdict(timing, limits, realtime=True)
    reasons = list(v["reasons"])
    fps = timing.get("frames_per_s")
    if rendered and timing.get("frames") is not None and fps is not None \
            and float(fps) < MIN_FRAMES_PER_S:
        reasons.append(f"{float(fps):.0f} frames/s (target {MIN_FRAMES_PER_S:g})")
    c = Check(not reasons, reasons, dict(timing), dict(v["limits"]))
    if not c.ok:
        c.advice = advice(timing)
    return c


def readiness(check: Check) -> str:
    """``READY`` or ``NOT READY: <reason>; <reason>``."""
    return "READY" if check.ok else "NOT READY: " + "; ".join(check.reasons)


def advice(timing: Mapping[str, Any]) -> list[str]:
    """The likely fixes for a timing failure, most likely first (for the researcher)."""
    out = []
    prio = str(timing.get("priority", ""))
    if not prio.startswith(("fifo", "high-priority-class", "nice")):
        why = prio[prio.find("(") + 1:-1] if "(" in prio else "not asked for"
        out.append("grant real-time priority (" + why + "): set `[timing] priority = \"fifo\"` "
                   "in the lab config and give the lab account an rtprio limit "
                   "(`/etc/security/limits.d/manctl.conf`: `USER - rtprio 20`, log in again) "
                   "or `setcap cap_sys_nice+ep` on the venv's Python (docs/experiment.md, "
                   "Priority)")
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        load = None
    cpus = os.cpu_count() or 1
    busy = f" (load average {load:.1f} on {cpus} cores)" if load is not None else ""
    out.append(f"close other programs: browsers, updates, backups, other experiments{busy}")
    out.append("check the PC with `python -m experiment bench --skip-session --video x11 "
               "--fullscreen` (128 s; READY or NOT READY with the numbers)")
    return out


def probe(spec, display, *, priority: str, spin_s: float, worker: Any = None,
          condition: str | None = None, seconds: float = PROBE_S) -> Check:
    """Run the real loop for ``seconds`` (≤ 10 s) with the virtual operator; nothing kept.

    Parameters
    ----------
    spec : experiment.plan.SessionSpec
    display : experiment.display.Display
        The subject's window: the frames are drawn there, as in a run.
    priority, spin_s : str, float
        The lab config's ``[timing]`` settings, as the runs use them.
    worker : experiment.realtime.ControlWorker, optional
        The session's control process (the runs use the same one).
    condition : str, optional
        The condition whose display is drawn (default: the first of the protocol).
    seconds : float
        Probe length, s.
    """
    from experiment.inputs import VirtualInput
    from experiment.runloop import RunRequest, execute_run
    from experiment.virtual import OperatorFactory

    seconds = float(min(max(seconds, 1.0), 10.0))
    short = spec.with_timing(run_in=0.0, measurement=seconds)
    cond = short.condition(condition) if condition else short.conditions[0]
    tmp = Path(tempfile.mkdtemp(prefix="manctl-preflight-"))
    t0 = time.monotonic()
    try:
        req = RunRequest(cond, "training", cond.condition.target_realisations[0], 1, 1,
                         tmp / "P_preflight_train_r001.parquet", {"subject": "P"}, seed=1)
        out = execute_run(short, req, VirtualInput(OperatorFactory()), display=display,
                          realtime=True, spin_s=spin_s, priority=priority, worker=worker)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    c = judge(out.timing, spec.timing.limits(), rendered=display is not None)
    c.timing["status"] = out.status
    if out.status not in ("complete", "timing"):  # window closed, Esc: the caller stops
        c.ok = False
        c.reasons.insert(0, f"the probe run ended as {out.status}: {out.reason}")
    c.duration_s = time.monotonic() - t0
    return c


class SessionPreflight:
    """The pre-flight check of a session; mixed into :class:`experiment.session.Session`
    (its ``spec``, ``opt``, ``screens``, ``display`` and control worker).

    Runs before the first run and after every resume, when a real-time loop will run and
    a researcher is there: not in ``--fast`` sessions (no real-time loop: ``make demo``
    stays as fast as before), not headless (nobody to choose), not with
    ``--skip-preflight`` (demos).  Each check and each choice is a manifest event
    ``preflight``.
    """

    def _preflight(self, m) -> None:
        from experiment.screens import StopSession

        opt = self.opt
        skipped = ("--fast: no real-time loop" if opt.fast else
                   "--skip-preflight" if not opt.preflight else
                   "unattended (headless)" if opt.headless or self.display is None else None)
        if skipped:
            m.event("preflight", skipped=skipped)
            m.save()
            opt.log(f"pre-flight timing check skipped ({skipped})")
            return
        first = next((c for c in m.order if not m.conditions[c]["done"]), m.order[0])
        attempt = 0
        while True:
            attempt += 1
            self.screens.show("preflight", "Please wait",
                              ["Checking the set-up.", "The first run will start shortly."])
            self._ensure_worker()
            check = probe(self.spec, self.display, priority=opt.config.priority,
                          spin_s=opt.config.spin_s, worker=self._worker, condition=first)
            if self.screens.stop_reason is not None or check.timing.get("status") == "aborted":
                raise StopSession(self.screens.stop_reason or self.screens.quit_reason())
            rec = {**check.record(), "attempt": attempt}
            opt.log(f"pre-flight timing check ({check.duration_s:.0f} s, condition {first}) "
                    f"{'passed' if check.ok else 'FAILED'}: {check.summary()}")
            if check.ok:
                m.event("preflight", **rec, choice="passed")
                m.save()
                return
            for r in check.reasons:
                opt.log(f"   {r}")
            for a in check.advice:
                opt.log(f"   fix: {a}")
            choice = self.screens.ask_researcher(
                "preflight-failed", "Researcher: set-up check",
                ["The set-up check did not pass.",
                 "The details and the likely fix are in the researcher's terminal."],
                {"r": "retry the check", "c": "continue (warning recorded)", "q": "quit"},
                auto="continue (warning recorded)")
            m.event("preflight", **rec, choice=choice)
            m.save()
            opt.log(f"pre-flight: researcher chose: {choice}")
            if choice.startswith("retry"):
                continue
            if choice.startswith("quit"):
                raise StopSession("researcher quit")
            return
