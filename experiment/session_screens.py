"""The session's screens between runs: instructions, the "ready" gate, breaks, the
researcher's decision after ``max_runs``, and waiting for a lost joystick.

:class:`SessionScreens` is the part of :class:`experiment.session.Session` that talks to
the subject and the researcher between runs through :class:`experiment.screens.Screens`
(which waits for keys only when a person is there) and writes what they decided into
the manifest.  ``_gate`` is set whenever the next run must wait for "ready" (after a
break, a condition change, a reconnect or a resume).
"""

from __future__ import annotations

import time

from hoid.exitcodes import ExitCode
from hoid.provenance import utc_now

from experiment.inputs import JoystickInput
from experiment.instructions import TITLES, instruction_lines
from experiment.manifest_writer import Manifest
from experiment.recovery import finish_condition
from experiment.scheduler import last_window

__all__ = ["SessionScreens"]


class SessionScreens:
    """Screens between runs (module docstring); mixed into
    :class:`experiment.session.Session`, whose ``spec``, ``opt``, ``screens``,
    ``display``, ``device`` and ``subject_dir`` it uses."""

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
                                  preview_time=cond.condition.preview_time, input_kind=self.opt.input_kind,
                                  texts=self.spec.instructions)
        self.screens.wait_key("instructions", TITLES[display], lines)
        self._shown_display = display

    def _ready(self, m: Manifest, act, cond) -> None:
        """The "ready" gate: instructions if the display type changed, then a key."""
        if cond.condition.display != self._shown_display:
            self._instructions(cond.condition.display, cond)
        subject, researcher = self._progress(m, act)
        if self.display is not None and not self.opt.headless:
            self.opt.log(f"ready: {researcher}: waiting for the subject (Enter or Space)")
        n = int(round(self.spec.countdown_s + 0.4999))
        self.screens.wait_key("ready", "Ready?", [subject, "Press Enter or Space to start."],
                              footer=f"The run starts after a {n} s countdown" if n else "")

    def _device_back(self, m: Manifest, noted: bool = False) -> int | None:
        """Wait for a lost joystick; DEVICE_LOST if it does not come back in time.
        ``noted``: the run that lost it recorded ``joystick lost`` already."""
        if not noted:
            m.event("joystick lost")
        if self._wait_reconnect():
            m.event("joystick reconnected")
            m.save()
            return None
        m.event("stopped", reason="joystick not reconnected")
        m.save()
        self.opt.log("joystick disconnected; reconnect it and continue with --resume")
        return ExitCode.DEVICE_LOST

    def _decide(self, m: Manifest, name: str) -> None:
        """After max_runs without steady performance: the researcher accepts or continues."""
        spec = self.spec
        rule = spec.plan.training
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
            {"a": f"accept the last {spec.plan.measurement_runs} runs",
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
        t0 = time.monotonic()
        how = self.screens.break_timer(self.spec.plan.break_s)
        m.add_break(after_condition=after, planned_s=self.spec.plan.break_s,
                    taken_s=round(time.monotonic() - t0, 1), ended=how, utc=utc_now())
        m.save()
        self._gate = True

    def _wait_reconnect(self) -> bool:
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
