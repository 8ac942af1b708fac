"""One run of a session: start it, record its outcome, act on its status.

:class:`SessionRuns` is the part of :class:`experiment.session.Session` that runs one
tracking run the scheduler asked for: the "ready" gate and countdown, the run's
manifest record (``running``, then its outcome), :func:`experiment.runloop.execute_run`,
and what each status means for the session.  A complete training run may end the
condition's training (:func:`experiment.scheduler.steady_after`); an ``aborted`` run is
kept and repeated; a ``timing`` run (the control loop missed the protocol's limits)
does not count for the training rule and is repeated: the subject sees only that the
next run will start shortly, the numbers and the likely fix go to the researcher's
console, and after ``[timing] max_repeats`` such runs of a condition (lab config,
default 3) the researcher decides whether to repeat again or to quit; an ``invalid``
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
from experiment.live import LiveStatus, run_line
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
        counts = {"complete": f"counts for {act.phase}", "timing": "not counted, repeated",
                  "aborted": "not counted, repeated", "invalid": "not counted, repeated"}
        self.opt.log(run_line(idx, cond.condition.id, act.phase, out,
                              counts.get(out.status, "not counted")) + f"  ({where})")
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
                         safe_path(self.subject_dir, name), base_meta, seed,
                         lsl_signal=self._lsl.signal if self._lsl is not None else None)
        self._ensure_worker()
        console = self.screens.console
        live = None
        if not opt.fast:  # the researcher's live status line of this run
            live = LiveStatus(f"run {idx} {cond.condition.id} {act.phase}",
                              self.spec.timing.duration, self.spec.timing.fs, enabled=opt.live)

        def on_event(ev: dict[str, Any]) -> None:
            # Esc, its answer, the stick lost: recorded (and so a marker) while the run goes on
            what = ev.pop("what")
            m.event(what, run_index=idx, run_file=name, **ev)

        try:
            return execute_run(self.spec, req, self.device, display=self.display,
                               realtime=not opt.fast, spin_s=opt.config.spin_s,
                               priority=opt.config.priority,
                               poll_events=None if self.display is not None else (lambda: []),
                               on_step=opt.on_step, worker=self._worker,
                               confirm=console.run_confirmation if console is not None else None,
                               on_progress=live.update if live is not None else None,
                               stop_reason=lambda: self.screens.stop_reason,
                               on_event=on_event)
        finally:
            if live is not None and live.close():
                self.opt.log.write(f"run {idx:3d} live: {live.text}")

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
            raise StopSession(self.screens.stop_reason or self.screens.quit_reason())
        if out.status == "invalid":
            last = m.data["events"][-1]
            noted = last.get("what") == "joystick lost" and last.get("run_index") == idx
            return self._device_back(m, noted=noted)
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
            self._timing_repeat(m, cond.condition.id, idx, out, verdict)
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

    def _timing_repeat(self, m: Manifest, name: str, idx: int, out: RunOutcome,
                       verdict: dict[str, Any] | None) -> None:
        """A run that missed the timing limits: the numbers and the likely fix to the
        researcher, a neutral screen to the subject, the researcher's decision after
        ``[timing] max_repeats`` of them in this condition."""
        from experiment.preflight import advice

        reasons = list((verdict or {}).get("reasons") or ["timing limits not met"])
        cap = self.opt.config.max_repeats
        since = max([e.get("after_run", 0) for e in m.data["events"]
                     if e.get("what") == "timing repeats" and e.get("condition") == name] or [0])
        n = sum(1 for r in m.runs if r["condition"] == name and r["status"] == "timing"
                and r["run_index"] > since)
        self.opt.log(f"run {idx:3d} TIMING ({name}, {n} of {cap} repeats): {'; '.join(reasons)}; "
                     "not counted, repeated")
        for a in advice(out.timing)[:2]:
            self.opt.log(f"   fix: {a}")
        if n < cap:
            self.screens.wait_key("next-run", "Please wait", ["The next run will start shortly."],
                                  footer="Press Enter when you are ready for the next run")
            return
        choice = self.screens.ask_researcher(
            "timing-repeats", "Researcher: set-up check",
            ["Several runs in a row could not be recorded properly.",
             "The details and the likely fix are in the researcher's terminal."],
            {"r": f"repeat the run (up to {cap} more timing repeats)",
             "q": "quit (fix the PC, then --resume)"},
            auto="quit (fix the PC, then --resume)", warn=False)
        m.event("timing repeats", condition=name, repeats=n, after_run=idx, choice=choice)
        m.save()
        if choice.startswith("quit"):
            raise StopSession("researcher quit")
