"""A session: a subject's whole experiment, from instructions to the last condition.

:class:`Session` asks :func:`experiment.scheduler.next_action` what to do, runs it, and
records the outcome in the manifest after every step, so ``--resume`` continues an
interrupted or crashed session exactly where it stopped (:mod:`experiment.recovery`).
Screens (:mod:`experiment.screens`) wait for keys only when a person is there;
``headless`` sessions go on by themselves.  Calibration is in :mod:`experiment.calibrate`.

Flow per run: a "ready" gate before the first run after the start, a resume, a break
or a condition change (the subject presses Enter or Space); a countdown; the run; the
score.  A run whose control-loop timing failed the protocol's limits (status
``"timing"``) is reported at once, does not count for the training rule and is repeated.

Exit codes of :meth:`Session.run` (:class:`hoid.exitcodes.ExitCode`): 0 finished,
4 stopped and resumable (window closed, SIGTERM, researcher quit, ``stop_after_runs``),
5 stopped because the joystick did not come back (resumable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable


from hoid.errors import OutputError, ParameterError
from hoid.exitcodes import ExitCode
from hoid.names import check_id, safe_path
from hoid.provenance import software, utc_now

from experiment import runfile as rf
from experiment.calibrate import calibration_for_session
from experiment.config import LocalConfig
from experiment.inputs import (InputDevice, JoystickInput, KeyboardInput, MouseInput,
                               VirtualInput, prepare_sdl_environment)
from experiment.instructions import TITLES, instruction_lines
from experiment.manifest_writer import Manifest, SessionExistsError
from experiment.plan import SessionSpec
from experiment.recovery import finish_condition, new_manifest, resume_manifest
from experiment.runloop import RunRequest, execute_run
from experiment.scheduler import last_window, next_action, steady_after
from experiment.screens import Screens, StopSession, stop_on_sigterm

__all__ = ["SessionOptions", "Session", "software_info", "INPUT_KINDS"]

INPUT_KINDS = ("joystick", "keyboard", "mouse", "virtual")


@dataclass
class SessionOptions:
    """How to run a session (the command line's options).

    ``reconnect_timeout``: s to wait for a lost joystick before stopping (resumable);
    ``None`` waits forever (a person is there), default 0 when headless.
    ``stop_after_runs``: stop (resumable) after this many runs in this call.
    ``order_row``: condition-order row (1-based) instead of the one from the subject id.
    ``require_analysable``: refuse, before anything starts, run timing that analysis
    would refuse (:meth:`SessionSpec.analysis_problems`); the command line sets it.
    ``calibration_file``: a calibration from ``python -m experiment calibrate``.
    ``on_step``: called with the sample index during runs; ``on_screen``: with the
    name of every screen shown (tests, demos).
    """

    data_dir: Path
    subject: str
    input_kind: str = "keyboard"
    headless: bool = False
    fast: bool = False
    resume: bool = False
    config: LocalConfig = field(default_factory=LocalConfig)
    seed: int | None = None
    reconnect_timeout: float | None = None
    stop_after_runs: int | None = None
    order_row: int | None = None
    require_analysable: bool = False
    calibration_file: str | Path | None = None
    on_step: Callable[[int], None] | None = None
    on_screen: Callable[[str], None] | None = None
    log: Callable[[str], None] = print

    def __post_init__(self) -> None:
        self.data_dir = Path(self.data_dir)
        if self.input_kind not in INPUT_KINDS:
            raise ParameterError(f"--input {self.input_kind!r} is not allowed; choose one of "
                                 f"{', '.join(INPUT_KINDS)}")
        if self.fast and self.input_kind != "virtual":
            raise ParameterError(f"--fast runs without a person and needs --input virtual, "
                                 f"got --input {self.input_kind}")
        # the subject id is a folder and part of every run-file name
        check_id("--subject", self.subject, error=ParameterError)
        if self.fast:
            self.headless = True
        if self.reconnect_timeout is None and self.headless:
            self.reconnect_timeout = 0.0


def software_info() -> dict[str, Any]:
    """Versions and git revision for run metadata: :func:`hoid.provenance.software` with
    the display stack's versions (``pygame``, ``sdl``)."""
    try:
        import pygame
    except ImportError:  # pragma: no cover
        return software(pygame=None, sdl=None)
    return software(pygame=pygame.version.ver, sdl=".".join(map(str, pygame.get_sdl_version())))


class Session:
    """One subject's session (see the module docstring).

    Parameters
    ----------
    spec : SessionSpec
    options : SessionOptions
    device : InputDevice, optional
        Use this device instead of building one from ``options.input_kind``.
    """

    def __init__(self, spec: SessionSpec, options: SessionOptions,
                 device: InputDevice | None = None):
        self.spec = spec
        self.opt = options
        self.subject_dir = safe_path(options.data_dir, options.subject)
        self.manifest_path = Manifest.path_for(options.data_dir, options.subject)
        self.device = device
        self._worker = None  # the control process kept for the session's real-time runs
        self.display = None
        self._pg = None
        console = None
        if options.config.console.researcher == "terminal" and not options.headless:
            from experiment.console import TerminalConsole

            console = TerminalConsole(options.log)
        self.screens = Screens(None, headless=options.headless, console=console,
                               on_screen=options.on_screen, log=options.log)
        self._gate = True  # the next run waits for "ready"
        self._shown_display: str | None = None  # display type of the last instructions

    # ================================================================== set-up
    def _make_device(self) -> InputDevice:
        kind, cfg = self.opt.input_kind, self.opt.config
        if kind == "virtual":
            from experiment.virtual import OperatorFactory

            return VirtualInput(OperatorFactory())
        if kind == "keyboard":
            return KeyboardInput(cfg.keyboard)
        if kind == "mouse":
            r = self.display.renderer
            return MouseInput(cfg.mouse, centre_px=r.now_px, px_per_inch=r.px_per_inch,
                              horizontal=cfg.display.orientation == "up")
        dev = JoystickInput(cfg.joystick)
        dev.require()
        return dev

    def _start_pygame(self) -> None:
        prepare_sdl_environment(headless=self.opt.headless)
        import pygame

        self._pg = pygame
        if not self.opt.fast:
            from experiment.display import Display

            self.display = Display(self.opt.config.display)
            pygame.event.set_allowed(None)
        pygame.joystick.init()
        self.screens.attach(self.display)

    def _plan_extra(self) -> dict[str, Any]:
        cfg = self.opt.config
        return {"analysable": not self.spec.analysis_problems(), "lab_config": cfg.source,
                "display_physical": cfg.physical or self.opt.fast,
                "console": cfg.console.researcher}

    # ================================================================== the session
    def run(self) -> int:
        """Run (or resume) the session; return the exit code (module docstring)."""
        spec, opt = self.spec, self.opt
        if not opt.resume and self.manifest_path.exists():
            raise SessionExistsError(
                f"a session for subject {opt.subject!r} already exists ({self.manifest_path}); "
                "continue it with --resume, or use another subject id or --data-dir")
        if opt.resume:
            Manifest.load(self.manifest_path)  # fail before opening a window
        if self.subject_dir.is_dir():  # left by a crash or a failed write
            rf.clean_temp_files(self.subject_dir)
        if opt.require_analysable:
            problems = spec.analysis_problems()
            if problems:
                raise ParameterError(problems[0])
        m = None
        with stop_on_sigterm(self.screens):
            try:
                self._start_pygame()
                if self.device is None:
                    self.device = self._make_device()
                self.screens.device = self.device
                self._ensure_worker()
                if opt.resume:
                    m = resume_manifest(spec, self.manifest_path, input_kind=opt.input_kind,
                                        log=opt.log)
                else:
                    m = new_manifest(spec, self.manifest_path, subject=opt.subject,
                                     input_kind=opt.input_kind, seed=opt.seed, fast=opt.fast,
                                     order_row=opt.order_row, extra_plan=self._plan_extra())
                calibration_for_session(self.screens, self.device, m, headless=opt.headless,
                                        file=opt.calibration_file)
                return self._loop(m)
            except StopSession as stop:
                if m is not None:
                    m.event("stopped", reason=stop.reason)
                    m.save()
                opt.log(f"session stopped ({stop.reason}); continue it with --resume")
                return ExitCode.RESUMABLE
            finally:
                if self._worker is not None:
                    self._worker.close()
                    self._worker = None

    def _ensure_worker(self) -> None:
        """Keep one control process for the session's real-time runs: its start (about
        1 s) is paid before the first screen, not at every run; it is replaced when it
        can no longer take the runs (e.g. a virtual joystick was attached since)."""
        if self.opt.fast:
            return
        n = self.spec.n_samples()
        if self._worker is None or not self._worker.usable(n):
            from experiment.realtime import ControlWorker

            if self._worker is not None:
                self._worker.close()
            self._worker = ControlWorker(n)

    def _loop(self, m: Manifest) -> int:
        spec, opt = self.spec, self.opt
        base_meta = {"subject": opt.subject, "session": m.data["session"],
                     "protocol": m.data["protocol"], "software": software_info()}
        runs_here = 0
        while True:
            self.screens.check_stop()
            act = next_action(spec, m.order, m.runs, m.conditions, m.breaks_done)
            if act.kind == "done":
                m.data["state"] = "complete"
                m.event("complete")
                m.save()
                opt.log(f"session of {opt.subject} complete: {len(m.runs)} runs")
                try:
                    self.screens.wait_key("finished", "Finished", ["Thank you!"],
                                          footer="Press Enter to close")
                except StopSession:
                    pass  # nothing is left to stop
                return ExitCode.OK
            if act.kind == "break":
                self._break(m, act.condition)
                continue
            if act.kind == "decide":
                self._decide(m, act.condition)
                continue
            if opt.stop_after_runs is not None and runs_here >= opt.stop_after_runs:
                m.event("stopped", reason="stop_after_runs")
                m.save()
                return ExitCode.RESUMABLE
            code = self._one_run(m, act, base_meta)
            runs_here += 1
            if code is not None:
                return code

    # ================================================================== steps
    def _progress(self, m: Manifest, act) -> tuple[str, str]:
        """(subject's line, researcher's line) saying where the session is."""
        pos = m.order.index(act.condition) + 1
        n_cond = sum(1 for r in m.runs if r["condition"] == act.condition) + 1
        subject = f"Condition {pos} of {len(m.order)}, run {n_cond}"
        return subject, (f"condition {pos} of {len(m.order)} ({act.condition}), run {n_cond} "
                         f"of it ({act.phase}), session run {m.next_run_index()}")

    def _instructions(self, display: str, cond) -> None:
        cfg = self.opt.config.display
        lines = instruction_lines(display, orientation=cfg.orientation,
                                  preview_time=cond.preview_time, input_kind=self.opt.input_kind,
                                  texts=self.spec.instructions)
        self.screens.wait_key("instructions", TITLES[display], lines)
        self._shown_display = display

    def _ready(self, m: Manifest, act, cond) -> None:
        """The "ready" gate: instructions if the display type changed, then a key."""
        if cond.display != self._shown_display:
            self._instructions(cond.display, cond)
        subject, researcher = self._progress(m, act)
        if self.display is not None and not self.opt.headless:
            self.opt.log(f"ready: {researcher}: waiting for the subject (Enter or Space)")
        n = int(round(self.spec.countdown_s + 0.4999))
        self.screens.wait_key("ready", "Ready?", [subject, "Press Enter or Space to start."],
                              footer=f"The run starts after a {n} s countdown" if n else "")

    def _device_back(self, m: Manifest) -> int | None:
        """Wait for a lost joystick; DEVICE_LOST if it does not come back in time."""
        if self._wait_reconnect():
            return None
        m.event("stopped", reason="joystick not reconnected")
        m.save()
        self.opt.log("joystick disconnected; reconnect it and continue with --resume")
        return ExitCode.DEVICE_LOST

    def _one_run(self, m: Manifest, act, base_meta) -> int | None:
        spec, opt = self.spec, self.opt
        if isinstance(self.device, JoystickInput) and not self.device.connected:
            # unplugged between runs (on a screen): no run starts without the stick
            code = self._device_back(m)
            if code is not None:
                return code
        cond = spec.condition(act.condition)
        if self._gate:
            self._ready(m, act, cond)
            self._gate = False
        self.screens.countdown(spec.countdown_s)
        idx = m.next_run_index()
        _, where = self._progress(m, act)
        name = rf.run_filename(opt.subject, cond.name, act.phase, idx)
        seed = (int(m.data["plan"]["seed"]) * 1_000_003 + idx) % (2 ** 32)
        m.add_run(run_index=idx, condition=cond.name, phase=act.phase,
                  condition_run_index=act.condition_run_index, realisation=act.realisation,
                  file=name, started_utc=utc_now(), seed=seed)
        self.screens.notify("run")
        req = RunRequest(cond, act.phase, act.realisation, idx, act.condition_run_index,
                         safe_path(self.subject_dir, name), base_meta, seed)
        self._ensure_worker()
        out = execute_run(spec, req, self.device, display=self.display,
                          realtime=not opt.fast, spin_s=opt.config.spin_s,
                          priority=opt.config.priority,
                          poll_events=None if self.display is not None else (lambda: []),
                          on_step=opt.on_step, worker=self._worker,
                          confirm=(self.screens.console.run_confirmation
                                   if self.screens.console is not None else None))
        verdict = getattr(out, "timing_verdict", None) or None
        if verdict is None and out.status == "timing":
            verdict = rf.read_meta(out.path).get("timing_verdict")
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
            # failure below is what the researcher needs to read (resume re-files the run)
        opt.log(f"run {idx:3d} {cond.name:>12s} {act.phase:15s} {out.status:9s} "
                f"rms_e={out.rms_e if out.rms_e is None else round(out.rms_e, 4)}  ({where})")
        if out.io_error is not None:
            # the disk is full or failing: nothing more can be recorded; what was written
            # stays recoverable, and the session continues with --resume after `recover`
            where = out.io_error["path"]
            opt.log(f"run {idx:3d} STOPPED: cannot write {where}: {out.io_error['error']}")
            try:
                self.screens.wait_key("score", "Data cannot be written", [
                    f"Cannot write {where}.", "The session stops; please call the researcher."],
                    warn=True, footer="Press Enter to close")
            except StopSession:
                pass
            raise OutputError(f"{where}: cannot write ({out.io_error['error']}); the session "
                              f"stopped; free space, run `python -m experiment recover "
                              f"{self.subject_dir}`, then continue with --resume")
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
            opt.log(f"run {idx:3d} TIMING: {'; '.join(reasons)}; not counted, repeated")
            self.screens.wait_key("score", "Run repeated: timing", [
                "The computer could not keep the 100 Hz control loop on time.",
                *reasons[:3], "This run does not count; it will be repeated."], warn=True,
                footer="Press Enter when you are ready for the next run")
            return None
        if act.phase == "training":
            sel = steady_after(spec, m.runs, cond.name)
            if sel is not None:
                finish_condition(m, self.subject_dir, cond.name, sel, steady=True,
                                 decision="rule")
        score = "-" if out.rms_e is None else f"{out.rms_e:.3f} inch"
        self.screens.wait_key("score", "Run complete", [f"RMS tracking error: {score}"],
                              footer="Press Enter when you are ready for the next run")
        if m.conditions[cond.name]["done"]:
            self._gate = True  # the next run is another condition's
        return None

    def _decide(self, m: Manifest, name: str) -> None:
        """After max_runs without steady performance: the researcher accepts or continues."""
        spec = self.spec
        rule = spec.rule
        done = [r for r in m.runs if r["condition"] == name and r["phase"] != "familiarisation"
                and r["status"] == "complete"]
        win = done[-rule.window:]
        cv_e = rule.measures([r["var_e"] for r in done])[0]
        cv_u = rule.measures([r["var_u"] for r in done])[0]
        pos = m.order.index(name) + 1
        lines = [f"Condition {name} ({pos} of {len(m.order)}): {len(done)} complete runs, "
                 "not steady.",
                 f"Last {len(win)} runs (var(e), var(u) in inch²):"]
        lines += [f"run {r['run_index']}: var(e) = {r['var_e']:.4g}, var(u) = {r['var_u']:.4g}"
                  for r in win]
        lines += [f"CV over these runs: var(e) {cv_e:.3f}, var(u) {cv_u:.3f}; "
                  f"steady needs both <= {rule.tolerance:g}"]
        self.opt.log(f"decision: condition {name}: {len(done)} runs without steady performance "
                     f"(CV var(e) {cv_e:.3f}, var(u) {cv_u:.3f}, tolerance {rule.tolerance:g})")
        choice = self.screens.ask_researcher(
            "decision", "Researcher: performance not steady", lines,
            {"a": f"accept the last {spec.measurement_runs} runs",
             "c": f"continue {rule.window} more runs"}, auto="accept")
        if choice.startswith("continue"):
            m.conditions[name]["continue_until"] = len(done) + rule.window
            m.event("continue training", condition=name, until=len(done) + rule.window,
                    cv_var_e=cv_e, cv_var_u=cv_u)
            m.save()
            return
        attended = not self.opt.headless and self.display is not None
        finish_condition(m, self.subject_dir, name, last_window(spec, m.runs, name),
                         steady=False,
                         decision="researcher accepted (A)" if attended
                         else "max_runs reached (unattended: accepted)")
        self._gate = True

    def _break(self, m: Manifest, after: str) -> None:
        import time

        t0 = time.monotonic()
        how = self.screens.break_timer(self.spec.break_s)
        m.data["breaks"].append({"after_condition": after, "planned_s": self.spec.break_s,
                                 "taken_s": round(time.monotonic() - t0, 1), "ended": how,
                                 "utc": utc_now()})
        m.save()
        self._gate = True

    def _wait_reconnect(self) -> bool:
        import time

        dev = self.device
        if not isinstance(dev, JoystickInput):
            return True
        timeout = self.opt.reconnect_timeout
        t_end = None if timeout is None else time.monotonic() + timeout
        self.screens.show("reconnect", "Reconnect the joystick",
                          ["The joystick was disconnected.",
                           "The run was stopped and kept (marked invalid)."], warn=True,
                          footer="Waiting for the joystick ...")
        while True:
            self.screens.events()  # hands JOYDEVICEADDED to the device; a quit stops
            if dev.connected:
                self._gate = True
                return True
            if t_end is not None and time.monotonic() >= t_end:
                return False
            time.sleep(0.02)
