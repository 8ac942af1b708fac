"""One run of a session: start it, record its outcome, act on its status.

:class:`SessionRuns` is the part of :class:`experiment.session.Session` that runs one
tracking run the scheduler asked for: the "ready" gate and countdown, the run's
manifest record (``running``, then its outcome), :func:`experiment.runloop.execute_run`,
and what each status means for the session.  A complete training run may end the
condition's training (:func:`experiment.scheduler.steady_after`); an ``aborted`` run is
kept and repeated; a ``timing`` run (the control loop missed the protocol's limits) is
reported at once, does not count for the training rule and is repeated; an ``invalid``
run (joystick lost) waits for the joystick; a run whose data cannot be written stops
the session (:class:`hoid.errors.OutputError`).  Repeats need no bookkeeping here: the
scheduler counts only complete runs.
"""

from __future__ import annotations

from typing import Any

from hoid.errors import OutputError
from hoid.names import safe_path
from hoid.provenance import utc_now

from experiment import runfile as rf
from experiment.inputs import JoystickInput
from experiment.manifest_writer import Manifest
from experiment.recovery import finish_condition
from experiment.runloop import RunOutcome, RunRequest, execute_run
from experiment.scheduler import steady_after
from experiment.screens import StopSession

__all__ = ["SessionRuns"]


class SessionRuns:
    """Runs of a session (module docstring); mixed into :class:`experiment.session.Session`,
    whose ``spec``, ``opt``, ``screens``, ``display``, ``device``, ``subject_dir`` and
    control worker it uses."""

    def _one_run(self, m: Manifest, act, base_meta) -> int | None:
        """Run what ``act`` asks for; an exit code when the session must stop, else None."""
        if isinstance(self.device, JoystickInput) and not self.device.connected:
            # unplugged between runs (on a screen): no run starts without the stick
            code = self._device_back(m)
            if code is not None:
                return code
        cond = self.spec.condition(act.condition)
        if self._gate:
            self._ready(m, act, cond)
            self._gate = False
        self.screens.countdown(self.spec.countdown_s)
        idx = m.next_run_index()
        _, where = self._progress(m, act)
        out = self._execute(m, act, cond, idx, base_meta)
        verdict = out.timing_verdict or None
        if verdict is None and out.status == "timing":
            verdict = rf.read_meta(out.path).get("timing_verdict")
        self._record(m, idx, out, verdict)
        self.opt.log(f"run {idx:3d} {cond.condition.id:>12s} {act.phase:15s} {out.status:9s} "
                     f"rms_e={out.rms_e if out.rms_e is None else round(out.rms_e, 4)}  ({where})")
        if out.io_error is not None:
            self._stop_on_disk_failure(idx, out)
        return self._after(m, act, cond, idx, out, verdict)

    def _execute(self, m: Manifest, act, cond, idx: int, base_meta) -> RunOutcome:
        """Record the run as ``running`` in the manifest and run it."""
        opt = self.opt
        name = rf.run_filename(opt.subject, cond.condition.id, act.phase, idx)
        seed = (int(m.data["plan"]["seed"]) * 1_000_003 + idx) % (2 ** 32)
        m.add_run(run_index=idx, condition=cond.condition.id, phase=act.phase,
                  condition_run_index=act.condition_run_index, realisation=act.realisation,
                  file=name, started_utc=utc_now(), seed=seed)
        self.screens.notify("run")
        req = RunRequest(cond, act.phase, act.realisation, idx, act.condition_run_index,
                         safe_path(self.subject_dir, name), base_meta, seed)
        self._ensure_worker()
        console = self.screens.console
        return execute_run(self.spec, req, self.device, display=self.display,
                           realtime=not opt.fast, spin_s=opt.config.spin_s,
                           priority=opt.config.priority,
                           poll_events=None if self.display is not None else (lambda: []),
                           on_step=opt.on_step, worker=self._worker,
                           confirm=console.run_confirmation if console is not None else None,
                           stop_reason=lambda: self.screens.stop_reason)

    def _record(self, m: Manifest, idx: int, out: RunOutcome, verdict: dict[str, Any] | None
                ) -> None:
        """The run's outcome into the manifest."""
        try:
            m.finish_run(idx, status=out.status, reason=out.reason, n_samples=out.n_samples,
                         var_e=out.var_e, var_u=out.var_u, rms_e=out.rms_e, ended_utc=utc_now(),
                         missed_steps=out.timing.get("missed_steps"),
                         lateness_p99_ms=out.timing.get("lateness_p99_ms"),
                         **({"timing_verdict": verdict} if verdict is not None else {}))
        except OSError:
            if out.io_error is None:
                raise
            # the disk that refused the journal refuses the manifest too: the journal
            # failure is what the researcher needs to read (resume re-files the run)

    def _stop_on_disk_failure(self, idx: int, out: RunOutcome) -> None:
        """The disk is full or failing: nothing more can be recorded; what was written
        stays recoverable, and the session continues with --resume after ``recover``."""
        where = out.io_error["path"]
        self.opt.log(f"run {idx:3d} STOPPED: cannot write {where}: {out.io_error['error']}")
        try:
            self.screens.wait_key("score", "Data cannot be written", [
                f"Cannot write {where}.", "The session stops; please call the researcher."],
                warn=True, footer="Press Enter to close")
        except StopSession:
            pass
        raise OutputError(f"{where}: cannot write ({out.io_error['error']}); the session "
                          f"stopped; free space, run `python -m experiment recover "
                          f"{self.subject_dir}`, then continue with --resume")

    def _after(self, m: Manifest, act, cond, idx: int, out: RunOutcome,
               verdict: dict[str, Any] | None) -> int | None:
        """What the run's status means for the session (module docstring)."""
        if self.screens.stop_reason is not None or (
                out.status == "aborted" and "window closed" in str(out.reason)):
            # the run is kept as aborted; the session stops, resumable
            raise StopSession(self.screens.stop_reason or "window closed")
        if out.status == "invalid":
            return self._device_back(m)
        if out.status == "aborted":
            choice = self.screens.ask_researcher(
                "run-ended", "Run ended", ["The run was stopped and saved (aborted).",
                                           "It does not count and will be repeated."],
                {"c": "continue with the next run", "q": "quit (resume later)"},
                auto="continue with the next run", warn=False)
            if choice.startswith("quit"):
                raise StopSession("researcher quit")
            return None
        if out.status == "timing":
            reasons = list((verdict or {}).get("reasons") or ["timing limits not met"])
            self.opt.log(f"run {idx:3d} TIMING: {'; '.join(reasons)}; not counted, repeated")
            self.screens.wait_key("score", "Run repeated: timing", [
                "The computer could not keep the 100 Hz control loop on time.",
                *reasons[:3], "This run does not count; it will be repeated."], warn=True,
                footer="Press Enter when you are ready for the next run")
            return None
        if act.phase == "training":
            sel = steady_after(self.spec, m.runs, cond.condition.id)
            if sel is not None:
                finish_condition(m, self.subject_dir, cond.condition.id, sel, steady=True,
                                 decision="rule")
        score = "-" if out.rms_e is None else f"{out.rms_e:.3f} inch"
        self.screens.wait_key("score", "Run complete", [f"RMS tracking error: {score}"],
                              footer="Press Enter when you are ready for the next run")
        if m.conditions[cond.condition.id]["done"]:
            self._gate = True  # the next run is another condition's
        return None
