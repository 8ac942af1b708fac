"""The tracking display (pygame): preview, pursuit and compensatory; text screens.

Preview display (Paper II Fig. 1): the target trajectory from now to τ_p ahead, the
current-target marker (hollow circle) and the plant-output marker (filled), on a time
axis pointing up (or to the right).  τ_p = 0 is the pursuit display (both markers only).
Compensatory: only the error, as the plant marker's offset ``x − f_t = −e`` from a fixed
centre reference, so pushing right moves it right as in the other displays.

Scaling: signals are in display inch; ``px_per_inch`` comes from the screen's physical
width (``[display] screen_width_in``), so one inch of signal is one inch on the screen.
The preview time axis uses ``time_scale_in_per_s`` inch per second.

:class:`Renderer` draws on any surface (the window, or an offscreen surface for the
replay); :class:`Display` owns the window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from hoid.errors import ParameterError

from experiment.config import DisplayConfig

__all__ = ["Renderer", "Display", "COLOURS", "WINDOW_NAME", "lost_reason"]

#: the window's title and WM class (X11 ``WM_CLASS`` res_name and res_class), so lab
#: scripts and window managers find and place it: ``xdotool search --class manctl``
WINDOW_NAME = "manctl"

COLOURS = {
    "background": (12, 12, 16),
    "axis": (70, 70, 80),
    "target": (235, 235, 235),
    "marker": (255, 170, 20),
    "text": (230, 230, 230),
    "dim": (150, 150, 160),
    "warn": (255, 90, 70),
}


@dataclass
class Renderer:
    """Draws frames of the tracking task on a pygame surface.

    Parameters
    ----------
    size : (int, int)
        Surface size, px.
    px_per_inch : float
        Scale of the signal axis.
    orientation : {"up", "right"}
        Direction of the preview time axis.
    time_scale_in_per_s : float
        Length of one second of preview on the time axis, inch.
    """

    size: tuple[int, int]
    px_per_inch: float
    orientation: str = "up"
    time_scale_in_per_s: float = 2.0

    def __post_init__(self) -> None:
        import pygame

        self._pg = pygame
        w, h = self.size
        if self.orientation == "up":
            self.now_px = (w // 2, int(h * 0.82))
        else:
            self.now_px = (int(w * 0.18), h // 2)
        self._font = None
        self.marker_r = max(4, int(round(0.09 * self.px_per_inch)))

    # ------------------------------------------------------------------ mapping
    def to_px(self, value: np.ndarray | float, ahead_s: np.ndarray | float = 0.0):
        """Screen coordinates of signal ``value`` (inch) at ``ahead_s`` seconds ahead."""
        v = np.asarray(value, dtype=float) * self.px_per_inch
        a = np.asarray(ahead_s, dtype=float) * self.time_scale_in_per_s * self.px_per_inch
        cx, cy = self.now_px
        if self.orientation == "up":
            return cx + v, cy - a
        return cx + a, cy - v

    def font(self, size: int):
        if self._font is None or self._font[0] != size:
            self._pg.font.init()
            self._font = (size, self._pg.font.Font(None, size))
        return self._font[1]

    # ------------------------------------------------------------------ frames
    def draw_tracking(self, surface, mode: str, preview: np.ndarray, fs: float, x: float,
                      *, max_points: int = 240) -> None:
        """One frame: ``preview[i] = f_t(t + i/fs)`` (``preview[0]`` is the current target),
        ``x`` the plant output, inch."""
        pg = self._pg
        surface.fill(COLOURS["background"])
        w, h = self.size
        cx, cy = self.now_px
        ax = COLOURS["axis"]
        if self.orientation == "up":
            pg.draw.line(surface, ax, (0, cy), (w, cy), 1)
            pg.draw.line(surface, ax, (cx, 0), (cx, h), 1)
        else:
            pg.draw.line(surface, ax, (cx, 0), (cx, h), 1)
            pg.draw.line(surface, ax, (0, cy), (w, cy), 1)
        r = self.marker_r
        if mode == "compensatory":
            px, py = self.to_px(x - float(preview[0]))
            pg.draw.line(surface, COLOURS["target"], *self._tick(cx, cy, 2 * r), 2)
            pg.draw.circle(surface, COLOURS["marker"], (int(px), int(py)), r)
            self._edge_marker(surface, x - float(preview[0]), COLOURS["marker"])
            return
        n = len(preview)
        if n > 1:
            step = max(1, (n - 1) // max_points)
            idx = np.arange(0, n, step)
            if idx[-1] != n - 1:
                idx = np.append(idx, n - 1)
            xs, ys = self.to_px(np.asarray(preview)[idx], idx / fs)
            pts = np.column_stack([xs, ys]).astype(int).tolist()
            pg.draw.lines(surface, COLOURS["target"], False, pts, 2)
        tx, ty = self.to_px(float(preview[0]))
        pg.draw.circle(surface, COLOURS["target"], (int(tx), int(ty)), r + 2, 2)
        px, py = self.to_px(x)
        pg.draw.circle(surface, COLOURS["marker"], (int(px), int(py)), r)
        self._edge_marker(surface, float(preview[0]), COLOURS["target"], hollow=True)
        self._edge_marker(surface, x, COLOURS["marker"])

    def visible_range(self) -> tuple[float, float]:
        """The signal values (inch) whose markers are inside the surface at "now"."""
        w, h = self.size
        cx, cy = self.now_px
        if self.orientation == "up":
            return -cx / self.px_per_inch, (w - 1 - cx) / self.px_per_inch
        return -(h - 1 - cy) / self.px_per_inch, cy / self.px_per_inch

    def _edge_marker(self, surface, value: float, colour, hollow: bool = False) -> None:
        """A triangle at the surface's edge, pointing out, where a marker at ``value``
        (inch) is out of view: the subject sees which way the cursor (filled) or the
        target (hollow) left the screen."""
        lo, hi = self.visible_range()
        if lo <= value <= hi:
            return
        size = 3 * self.marker_r
        w, h = self.size
        cx, cy = self.now_px
        out = 1 if value > hi else -1
        if self.orientation == "up":
            tip = (w - 1 if out > 0 else 0, cy)
            base = ((tip[0] - out * size, cy - size), (tip[0] - out * size, cy + size))
        else:  # the signal axis points up: +value is towards the top
            tip = (cx, 0 if out > 0 else h - 1)
            base = ((cx - size, tip[1] + out * size), (cx + size, tip[1] + out * size))
        self._pg.draw.polygon(surface, colour, [tip, *base], 2 if hollow else 0)

    def _tick(self, cx: int, cy: int, half: int):
        if self.orientation == "up":
            return (cx, cy - half), (cx, cy + half)
        return (cx - half, cy), (cx + half, cy)

    def draw_message(self, surface, title: str, lines: Sequence[str] = (), *,
                     footer: str = "", warn: bool = False) -> None:
        """A text screen: title, body lines, footer (e.g. which key continues)."""
        surface.fill(COLOURS["background"])
        w, h = self.size
        big = max(24, h // 12)
        y = h // 4
        t = self.font(big).render(title, True, COLOURS["warn"] if warn else COLOURS["text"])
        surface.blit(t, t.get_rect(center=(w // 2, y)))
        y += int(big * 1.4)
        body = self.font(max(18, h // 24))
        for line in lines:
            s = body.render(line, True, COLOURS["text"])
            surface.blit(s, s.get_rect(center=(w // 2, y)))
            y += int(s.get_height() * 1.3)
        if footer:
            s = body.render(footer, True, COLOURS["dim"])
            surface.blit(s, s.get_rect(center=(w // 2, int(h * 0.85))))


class Display:
    """The window: opens it (windowed or fullscreen), owns a :class:`Renderer`.

    ``refresh_hz`` is the configured rate, else the display's reported one, else 60 Hz.
    """

    def __init__(self, config: DisplayConfig):
        import pygame

        self._pg = pygame
        self.config = config
        _set_window_class()
        pygame.display.init()
        flags = 0
        size = (config.width_px, config.height_px)
        index = getattr(config, "index", 0)  # the lab config's monitor
        n_displays = pygame.display.get_num_displays()
        if index >= n_displays:
            raise ParameterError(f"[display] index = {index} is invalid; allowed: 0..{n_displays - 1} "
                                 "(`python -m experiment devices` lists the displays)")
        if config.fullscreen:
            flags |= pygame.FULLSCREEN
            desk = pygame.display.get_desktop_sizes()[index]
            if desk[0] > 0 and desk[1] > 0:
                size = desk
        pygame.display.set_caption(WINDOW_NAME)
        self.surface, self.vsync = _open(pygame, size, flags, index,
                                         vsync=getattr(config, "vsync", True))
        pygame.display.set_caption(WINDOW_NAME)
        self.size = self.surface.get_size()
        # the physical width covers the surface actually opened
        self.px_per_inch = self.size[0] / config.screen_width_in
        rate = config.refresh_hz
        if not rate:
            try:
                rate = float(pygame.display.get_current_refresh_rate() or 0)
            except (AttributeError, pygame.error):
                rate = 0.0
        self.refresh_hz = rate or 60.0
        self.driver = pygame.display.get_driver()
        if self.driver == "x11":
            _x11_plain_title(pygame, WINDOW_NAME)
            _x11_catch_errors(pygame)
        self.renderer = Renderer(self.size, self.px_per_inch, config.orientation,
                                 config.time_scale_in_per_s)

    def flip(self) -> None:
        self._pg.display.flip()

    @staticmethod
    def lost_reason() -> str | None:
        """Why the window can no longer be used (:func:`lost_reason`), else None."""
        return lost_reason()

    def events(self) -> list:
        """The window's pending events; a quit event is added once the X server has
        reported the window gone (destroyed by a lab script, ``xdotool windowclose``, or
        any request of SDL's refused): the session stops as when the window is closed."""
        evs = self._pg.event.get()
        if lost_reason() is not None:
            evs.append(self._pg.event.Event(self._pg.QUIT))
        return evs

    def message(self, title: str, lines: Sequence[str] = (), *, footer: str = "",
                warn: bool = False) -> None:
        self.renderer.draw_message(self.surface, title, lines, footer=footer, warn=warn)
        self.flip()

    def meta(self) -> dict[str, Any]:
        return {"width_px": self.size[0], "height_px": self.size[1],
                "refresh_hz": self.refresh_hz, "px_per_inch": self.px_per_inch,
                "orientation": self.config.orientation, "fullscreen": self.config.fullscreen,
                "time_scale_in_per_s": self.config.time_scale_in_per_s,
                "driver": self.driver, "rendered": True, "vsync": self.vsync,
                # markers out of view: a triangle at the window edge (docs/experiment.md)
                "edge_markers": True, "visible_range_in": list(self.renderer.visible_range())}

    def close(self) -> None:
        self._pg.display.quit()


def _open(pygame: Any, size: tuple[int, int], flags: int, index: int, *,
          vsync: bool) -> tuple[Any, str]:
    """Open the window, asking for vsync where a video driver can sync a flip.

    With vsync the flip waits for the display's refresh, so a frame is never torn and
    the step -> frame delay recorded per run includes that wait. The wait happens in the
    window process only; the control loop runs in its own process and keeps its
    schedule. pygame asks for vsync through its renderer (``SCALED``; the window keeps
    the requested size, so nothing is scaled). The second element says what was asked
    and what came of it: ``"requested"`` (the driver may still flip without waiting:
    Xvfb and software renderers do; the recorded frame intervals show it),
    ``"off"`` (lab config ``vsync = false``), ``"not offered"`` (a driver without a
    screen: dummy, offscreen) or ``"refused: <reason>"`` (opened without it).
    """
    driver = pygame.display.get_driver()
    if not vsync:
        return pygame.display.set_mode(size, flags, display=index), "off"
    if driver in ("dummy", "offscreen"):
        return pygame.display.set_mode(size, flags, display=index), "not offered"
    try:
        return pygame.display.set_mode(size, flags | pygame.SCALED, display=index,
                                       vsync=1), "requested"
    except pygame.error as exc:
        return pygame.display.set_mode(size, flags, display=index), f"refused: {exc}"


def _set_window_class() -> None:
    """``SDL_VIDEO_X11_WMCLASS=manctl`` before SDL opens the display.

    pygame sets it at import to the script's name (``__main__.py``, ``-c``) unless it was
    set before; a value the lab set before starting Python is kept.
    """
    import os
    import sys

    key = "SDL_VIDEO_X11_WMCLASS"
    if os.environ.get(key) in (None, os.path.basename(sys.argv[0]) if sys.argv else None):
        os.environ[key] = WINDOW_NAME


def _x11_plain_title(pygame, title: str) -> None:
    """Also store the title as a plain ``WM_NAME`` (X11 only, best effort).

    SDL writes the title as ``UTF8_STRING`` only, which older lab tools cannot read
    (``xdotool search --name`` of xdotool 3.2016 finds nothing); ``XStoreName`` on SDL's
    own connection adds the Latin-1 form.
    """
    import ctypes

    try:
        info = pygame.display.get_wm_info()
        win, cap = info.get("window"), info.get("display")
        if not win or cap is None:
            return
        get = ctypes.pythonapi.PyCapsule_GetPointer
        get.restype = ctypes.c_void_p
        get.argtypes = [ctypes.py_object, ctypes.c_char_p]
        dpy = get(cap, b"display")
        x11 = ctypes.CDLL("libX11.so.6")
        x11.XStoreName.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_char_p]
        x11.XFlush.argtypes = [ctypes.c_void_p]
        x11.XStoreName(dpy, win, title.encode("latin-1"))
        x11.XFlush(dpy)
    except (OSError, ValueError, AttributeError, pygame.error):
        pass  # the UTF-8 title stays; nothing a run depends on


# ---------------------------------------------------------------- X errors
# Xlib's default error handler prints the failed request and calls exit(1); SDL's own
# handler (set when its X11 driver starts) ends by calling it.  A window destroyed from
# outside the process (``xdotool windowclose``, a lab script's ``XDestroyWindow``) makes
# SDL's next request on it fail (BadWindow, BadDrawable): the session would end with
# exit status 1 and an X dump, its run in progress left unfiled.  The handler below is
# the process's X error handler once a window is open: it records the first error and
# returns (Xlib then goes on); :meth:`Display.events` turns it into a quit event, so the
# session stops resumably and files the run as after a window close.  It calls nothing
# on the display, as Xlib requires of an error handler, and chains to no earlier
# handler: SDL saves the handler it replaces each time its video starts, so chaining
# could call itself again.
_X_ERROR: dict[str, Any] = {}  # the first X error: {"code", "request", "resource", "ours"}
_X_WINDOWS: set[int] = set()  # the X window ids of this process's windows
_X_HANDLER: Any = None  # the ctypes callback (kept alive while Xlib may call it)

_X_ERROR_NAMES = {3: "BadWindow", 4: "BadPixmap", 8: "BadMatch", 9: "BadDrawable",
                  11: "BadAlloc", 13: "BadGC"}


def lost_reason() -> str | None:
    """Why this process's window can no longer be used, else None.

    ``"window closed"`` when the X server reported the window gone (destroyed from
    outside); the error's name and request otherwise.
    """
    if not _X_ERROR:
        return None
    if _X_ERROR["ours"]:
        return "window closed"
    name = _X_ERROR_NAMES.get(_X_ERROR["code"], f"error {_X_ERROR['code']}")
    return f"X server error {name} (request {_X_ERROR['request']}.{_X_ERROR['minor']})"


def _x11_catch_errors(pygame) -> None:
    """Make the X error handler above the process's (X11 only, best effort)."""
    import ctypes

    global _X_HANDLER

    class XErrorEvent(ctypes.Structure):
        _fields_ = [("type", ctypes.c_int), ("display", ctypes.c_void_p),
                    ("resourceid", ctypes.c_ulong), ("serial", ctypes.c_ulong),
                    ("error_code", ctypes.c_ubyte), ("request_code", ctypes.c_ubyte),
                    ("minor_code", ctypes.c_ubyte)]

    try:
        win = pygame.display.get_wm_info().get("window")
        x11 = ctypes.CDLL("libX11.so.6")  # the library SDL loaded: one handler per process
    except (OSError, AttributeError, pygame.error):
        return
    if win:
        _X_WINDOWS.add(int(win))
    if _X_HANDLER is None:
        proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(XErrorEvent))

        def on_error(dpy, ev) -> int:
            e = ev.contents
            if not _X_ERROR:
                _X_ERROR.update(code=e.error_code, request=e.request_code,
                                minor=e.minor_code, resource=e.resourceid,
                                ours=e.resourceid in _X_WINDOWS)
            return 0

        _X_HANDLER = proto(on_error)
    x11.XSetErrorHandler.restype = ctypes.c_void_p
    x11.XSetErrorHandler.argtypes = [type(_X_HANDLER)]
    _X_ERROR.clear()  # a new window: errors of a closed one are past
    x11.XSetErrorHandler(_X_HANDLER)
