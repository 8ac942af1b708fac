"""A session: a subject's whole experiment, from instructions to the last condition.

This module holds the session's flow: its options, setting up the window, input device
and control process, and the loop over the scheduler's actions.  The jobs of a session
live beside it: one run and its outcome in :mod:`experiment.session_runs`, the screens
between runs (instructions, "ready", breaks, the researcher's decision, reconnecting a
joystick) in :mod:`experiment.session_screens`, the manifest in
:mod:`experiment.manifest_writer` and its creation and resumption in
:mod:`experiment.recovery`.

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

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable


from hoid.errors import OutputError, ParameterError, output_error
from hoid.exitcodes import ExitCode
from hoid.names import check_id, safe_path
from hoid.provenance import software

from experiment import runfile as rf
from experiment.calibrate import calibration_for_session, load_calibration
from experiment.config import LocalConfig
from experiment.inputs import (InputDevice, JoystickInput, KeyboardInput, MouseInput,
                               VirtualInput, prepare_sdl_environment)
from experiment.manifest_writer import Manifest, SessionExistsError
from experiment.live import LOG_NAME, SessionLog, event_line
from experiment.plan import SessionSpec
from experiment.preflight import SessionPreflight
from experiment.recovery import new_manifest, resume_manifest
from experiment.runfile.lock import SubjectLock
from experiment.scheduler import next_action
from experiment.screens import Screens, StopSession, stop_on_sigterm
from experiment.session_runs import SessionRuns
from experiment.session_screens import SessionScreens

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
    ``lsl``: publish LSL markers and the control signal (:mod:`experiment.lsl`) even
    when the lab config's ``[lsl] enabled`` is false.
    ``preflight``: the pre-flight timing check before the first run and after a resume
    (:class:`experiment.preflight.SessionPreflight`; ``--skip-preflight`` sets it False).
    ``live``: the live status line during each real-time run (:mod:`experiment.live`;
    the command line sets it unless ``--quiet``).  Every line given to ``log`` is also
    written to the session log beside the manifest.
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
    lsl: bool = False
    preflight: bool = True
    live: bool = False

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


class Session(SessionRuns, SessionScreens, SessionPreflight):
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
        self.subject_dir = safe_path(options.data_dir, options.subject)
        # every line for the researcher also goes to the session log beside the manifest
        options = replace(options, log=SessionLog(options.log, self.subject_dir / LOG_NAME))
        self.opt = options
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
        self._lsl = None  # experiment.lsl.LslSession while the session runs with LSL
        self._lsl_signal = None  # its signal outlet (experiment.lsl.signal_spec)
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
        """Run (or resume) the session; return the exit code (module docstring).

        The subject folder's lock (:class:`experiment.runfile.lock.SubjectLock`) is held
        from before the manifest is read or created until the session ends: a second
        session, resume, ``recover`` or ``analysis import`` of the subject is refused
        (exit status 6).
        """
        fresh = not os.path.lexists(self.subject_dir)
        lock = self._lock()
        try:
            return self._run_locked()
        finally:
            # a new subject folder left empty (the session could not start) goes again
            lock.release(remove_folder=fresh)

    def _lock(self) -> SubjectLock:
        data_dir = self.opt.data_dir
        if data_dir.exists() and not data_dir.is_dir():
            raise OutputError(f"--data-dir {data_dir}: not a folder; allowed: a data folder "
                              "(created if missing)")
        try:
            self.subject_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise output_error(self.subject_dir, exc) from None
        lock = SubjectLock(self.subject_dir, command="experiment session"
                           + (" --resume" if self.opt.resume else "")).acquire()
        if lock.stale_line():
            self.opt.log(lock.stale_line())
        return lock

    def _run_locked(self) -> int:
        spec, opt = self.spec, self.opt
        created = False
        if not opt.resume and os.path.lexists(self.manifest_path):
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
        lsl_on = opt.lsl or opt.config.lsl.enabled
        if lsl_on:
            from experiment.lsl import require_pylsl

            from experiment.lsl import signal_spec

            require_pylsl()  # one line saying how to install it, before a window opens
            self._lsl_signal = signal_spec(opt.config.lsl.prefix, opt.subject,
                                           spec.timing.fs)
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
                    if opt.calibration_file is not None:  # refused before session.json exists
                        load_calibration(opt.calibration_file)
                    m = new_manifest(spec, self.manifest_path, subject=opt.subject,
                                     input_kind=opt.input_kind, seed=opt.seed, fast=opt.fast,
                                     order_row=opt.order_row, extra_plan=self._plan_extra())
                    created = True
                if lsl_on:
                    from experiment.lsl import open_for_session

                    self._lsl = open_for_session(self, m)
                m.listen(self._on_event)
                calibration_for_session(self.screens, self.device, m, headless=opt.headless,
                                        file=opt.calibration_file)
                self._preflight(m)
                return self._loop(m)
            except StopSession as stop:
                if m is not None:
                    m.event("stopped", reason=stop.reason)
                    m.save()
                opt.log(f"session stopped ({stop.reason}); continue it with --resume")
                return ExitCode.RESUMABLE
            except BaseException:
                # a new session that failed before its first run leaves nothing behind
                if created and m is not None and not m.runs:
                    self.manifest_path.unlink(missing_ok=True)
                raise
            finally:
                if self._worker is not None:
                    self._worker.close()
                    self._worker = None
                if self._lsl is not None:
                    self._lsl.close(None if m is None else m.data.get("state"))
                    self._lsl = None
                self.opt.log.close()

    def _on_event(self, ev: dict[str, Any]) -> None:
        """A session event on the researcher's console (and so in the session log)."""
        line = event_line(ev)
        if line is not None:
            self.opt.log(line)

    def _ensure_worker(self) -> None:
        """Keep one control process for the session's real-time runs: its start (about
        1 s) is paid before the first screen, not at every run; it is replaced when it
        can no longer take the runs (e.g. a virtual joystick was attached since)."""
        if self.opt.fast:
            return
        n = self.spec.timing.n_samples
        if self._worker is None or not self._worker.usable(n):
            from experiment.realtime import ControlWorker

            if self._worker is not None:
                self._worker.close()
            self._worker = ControlWorker(n, lsl_signal=self._lsl_signal)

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
