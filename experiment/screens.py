"""The session's screens between runs, and how a session is stopped.

Every screen (instructions, ready gate, countdown, score, run menu, break, decision,
reconnect, calibration) pumps the event queue while it waits.  Closing the window (an
SDL quit event) and SIGTERM mean one thing everywhere: **stop the session, resumable**
-- :class:`StopSession` is raised, the session records the stop and exits with
:data:`hoid.exitcodes.ExitCode.RESUMABLE`; a decision is never taken by closing a window.
SDL itself turns SIGTERM into a quit event; :func:`stop_on_sigterm` installs a handler
that does the same and also remembers the signal, so a session stops even where no
window is open (``--fast``).

Researcher screens (decisions, the menu after an aborted run) go to the researcher
console when the lab config says ``[console] researcher = "terminal"``
(:mod:`experiment.console`); the subject then sees "please wait".
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from typing import Any, Callable, Iterator, Mapping, Sequence

__all__ = ["StopSession", "Screens", "stop_on_sigterm"]


class StopSession(Exception):
    """The session stops here, resumable (window closed, SIGTERM, researcher quit)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class Screens:
    """Text screens on the subject's display, answered by keys or on the console.

    Parameters
    ----------
    display : experiment.display.Display or None
        None (``--fast``): no screens; only stops are noticed.
    headless : bool
        Screens are drawn but continue by themselves (``auto`` answers).
    console : experiment.console.TerminalConsole, optional
        Where researcher questions go; None: on the subject's screen.
    on_screen : callable, optional
        Called with the screen's name whenever one is shown (tests, demos).
    log : callable
        One line for the researcher.
    """

    CONTINUE = "Press Enter or Space to continue"

    def __init__(self, display: Any, *, headless: bool, console: Any = None,
                 on_screen: Callable[[str], None] | None = None,
                 log: Callable[[str], None] = print):
        self.display = display
        self.headless = headless
        self.console = console
        self.on_screen = on_screen
        self.log = log
        self.device: Any = None  # the input device sees every event (hot-plug)
        self.stop_reason: str | None = None
        self._pg = None
        self.attach(display)

    def attach(self, display: Any) -> None:
        """Show the screens on ``display`` (None: no screens)."""
        self.display = display
        if display is not None:
            import pygame

            self._pg = pygame
            self.continue_keys = {pygame.K_RETURN: "continue", pygame.K_KP_ENTER: "continue",
                                  pygame.K_SPACE: "continue"}

    # ------------------------------------------------------------------ events and stops
    def request_stop(self, reason: str) -> None:
        """Ask the session to stop (from a signal handler): the next screen or run ends."""
        self.stop_reason = reason
        try:
            import pygame

            if pygame.display.get_init():  # a run in progress sees it as a window close
                pygame.event.post(pygame.event.Event(pygame.QUIT))
        except Exception:  # pygame not started yet: the flag is enough
            pass

    def check_stop(self) -> None:
        if self.stop_reason is not None:
            raise StopSession(self.stop_reason)

    def events(self) -> list:
        """Pending events (handed to the input device first); a quit event stops."""
        self.check_stop()
        if self._pg is None:
            return []
        evs = self.display.events()  # a window destroyed from outside adds a quit event
        for ev in evs:
            if self.device is not None:
                self.device.handle_event(ev)
            if ev.type == self._pg.QUIT:
                self.stop_reason = self.stop_reason or self.quit_reason()
        self.check_stop()
        return evs

    def quit_reason(self) -> str:
        """Why the window quit: ``"window closed"`` (also when it was destroyed from
        outside), or the X server error that made it unusable
        (:func:`experiment.display.lost_reason`)."""
        lost = self.display.lost_reason() if self.display is not None else None
        return lost or "window closed"

    def notify(self, name: str) -> None:
        if self.on_screen is not None:
            self.on_screen(name)

    # ------------------------------------------------------------------ screens
    def show(self, name: str, title: str, lines: Sequence[str] = (), *, footer: str = "",
             warn: bool = False) -> None:
        """Draw a screen without waiting."""
        if self.display is not None:
            self.display.message(title, list(lines), footer=footer, warn=warn)
        self.notify(name)

    def wait_key(self, name: str, title: str, lines: Sequence[str] = (), *,
                 footer: str = CONTINUE, keys: Mapping[int, str] | None = None,
                 warn: bool = False, auto: str = "continue") -> str:
        """Show a screen and wait for one of ``keys`` (default Enter/Space → "continue").

        Headless and ``--fast`` sessions return ``auto`` at once.
        """
        self.events()  # keys pressed before the screen appeared do not answer it
        self.show(name, title, lines, footer=footer, warn=warn)
        if self.display is None or self.headless:
            self.events()
            return auto
        keys = keys or self.continue_keys
        t_redraw = time.monotonic() + 0.5
        while True:
            for ev in self.events():
                if ev.type == self._pg.KEYDOWN and ev.key in keys:
                    return keys[ev.key]
            if time.monotonic() >= t_redraw:  # a window that was covered is drawn again
                self.display.message(title, list(lines), footer=footer, warn=warn)
                t_redraw += 0.5
            time.sleep(0.02)

    def ask_researcher(self, name: str, title: str, lines: Sequence[str],
                       answers: Mapping[str, str], *, auto: str, warn: bool = True) -> str:
        """A researcher question; ``answers`` maps a letter ("a") to the answer.

        On the subject's screen the letters are keys; with a terminal console the
        question is asked there and the subject sees "please wait".  Closing the window
        or SIGTERM stop the session; nothing else answers.
        """
        footer = "   ".join(f"{k.upper()}: {v}" for k, v in answers.items())
        if self.display is None or self.headless:
            self.show(name, title, lines, footer=footer, warn=warn)
            self.events()
            return auto
        if self.console is None:
            pg = self._pg
            keys = {pg.key.key_code(k): v for k, v in answers.items()}
            return self.wait_key(name, title, lines, footer=footer, keys=keys, warn=warn)
        self.events()
        self.console.ask(title, list(lines), answers)
        self.show(name, "Please wait", ["The researcher is setting up the next step."],
                  footer="")
        while True:
            self.events()
            got = self.console.answer(answers)
            if got is not None:
                return got
            time.sleep(0.05)

    def countdown(self, seconds: float, lines: Sequence[str] = ("Get ready",)) -> None:
        """Whole-second countdown before a run (none when headless)."""
        if self.display is None or self.headless:
            self.events()
            return
        n = max(0, int(round(seconds + 0.4999)))
        for i in range(n, 0, -1):
            self.show("countdown", str(i), lines, footer="")
            t_end = time.monotonic() + 1.0
            while time.monotonic() < t_end:
                self.events()
                time.sleep(0.01)

    def break_timer(self, seconds: float) -> str:
        """The break: a timer; the researcher ends it early with E.  How it ended."""
        if self.display is None or self.headless:
            self.events()
            return "skipped (unattended)"
        pg = self._pg
        t_end = time.monotonic() + seconds
        if self.console is not None:
            self.console.ask("Break", [f"{seconds:g} s break"], {"e": "end the break"})
        self.notify("break")
        shown = None
        while time.monotonic() < t_end:
            left = int(t_end - time.monotonic() + 0.999)
            if left != shown:
                self.display.message("Break", [f"{left // 60:d}:{left % 60:02d} left"],
                                     footer="Researcher: E ends the break")
                shown = left
            for ev in self.events():
                if ev.type == pg.KEYDOWN and ev.key == pg.K_e:
                    return "ended by researcher"
            if self.console is not None and self.console.answer({"e": "end"}):
                return "ended by researcher"
            time.sleep(0.05)
        return "timer"


@contextlib.contextmanager
def stop_on_sigterm(screens: Screens) -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP (the terminal that started the session closed)
    ask ``screens`` to stop the session (resumable, reason ``"SIGTERM"``/``"SIGHUP"``).

    Installed before SDL starts, so SDL keeps this handler instead of its own (it only
    installs one where none is set).  Only the main thread can set handlers; elsewhere
    this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):  # runs in the main thread between two bytecodes
        screens.request_stop(signal.Signals(signum).name)

    sigs = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        # None: the old handler was not Python's (SDL's, from an earlier start)
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
