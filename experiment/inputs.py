"""Input devices behind one small interface: joystick, keyboard, mouse, virtual operator.

Every device turns its raw value into the control output ``u`` (inch) once per control
step: ``u, raw = device.read(preview, x)``, where ``preview[i] = f_t(t + i/fs)`` from now
to τ_p ahead and ``x`` is the current plant output (only the virtual operator uses
them).  Events from pygame's queue are offered to :meth:`InputDevice.handle_event`,
which returns ``"lost"`` when the device disappeared.

The joystick is tracked by its SDL instance id through JOYDEVICEADDED /
JOYDEVICEREMOVED; ``SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS`` is set before SDL starts
(:func:`prepare_sdl_environment`) so the stick keeps working while the window is not
focused.

Real-time runs sample the device in their own control process
(:mod:`experiment.realtime`): the device object is pickled there after
:meth:`InputDevice.start_run`.  The joystick reopens itself in that process (which
owns its own SDL joystick subsystem and sees hot-plug events itself); keyboard and
mouse events come from the window's event pump and are forwarded to it.
"""

from __future__ import annotations

import abc
import math
import os
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from hoid.errors import ParameterError

from experiment.config import JoystickConfig, KeyboardConfig, MouseConfig

__all__ = ["prepare_sdl_environment", "Calibration", "InputDevice", "JoystickInput",
           "KeyboardInput", "MouseInput", "VirtualInput", "NoJoystickError"]


def prepare_sdl_environment(headless: bool = False) -> None:
    """Set SDL environment variables; call before pygame initialises SDL."""
    os.environ["SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS"] = "1"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    if headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"


class NoJoystickError(ParameterError):
    """No joystick (matching the configured name) is connected."""


@dataclass(frozen=True)
class Calibration:
    """Joystick calibration in raw axis units: rest position and both end stops."""

    centre: float = 0.0
    minimum: float = -1.0
    maximum: float = 1.0

    def __post_init__(self) -> None:
        if not self.minimum < self.centre < self.maximum:
            raise ParameterError(f"joystick calibration needs min < centre < max, got "
                                 f"min={self.minimum}, centre={self.centre}, max={self.maximum}")

    def normalise(self, raw: float, dead_zone: float = 0.0) -> float:
        """Raw axis value → deflection in [−1, 1] (0 at rest), with optional dead zone."""
        d = raw - self.centre
        c = d / (self.maximum - self.centre) if d >= 0 else d / (self.centre - self.minimum)
        c = max(-1.0, min(1.0, c))
        if dead_zone > 0:
            a = abs(c)
            c = 0.0 if a <= dead_zone else math.copysign((a - dead_zone) / (1 - dead_zone), c)
        return c

    def to_dict(self) -> dict[str, float]:
        return {"centre": self.centre, "min": self.minimum, "max": self.maximum}


class InputDevice(abc.ABC):
    """Base class: one value per control step."""

    kind: str = "none"
    name: str = ""
    #: whether the device works without a human (the virtual operator)
    autonomous: bool = False

    def start_run(self, *, condition: Any, fs: float, seed: int) -> None:
        """Prepare for a run (reset filters / operator state)."""

    def handle_event(self, event: Any) -> str | None:
        """Look at one pygame event; return ``"lost"`` if this device disappeared."""
        return None

    @abc.abstractmethod
    def read(self, preview: np.ndarray, x: float) -> tuple[float, float]:
        """One control step: ``(u, raw)`` from the previewed target and plant output."""

    def meta(self) -> dict[str, Any]:
        return {"kind": self.kind, "name": self.name, "guid": None, "calibration": None,
                "axis": None, "sign": None, "gain": None, "dead_zone": None, "virtual": None}


class JoystickInput(InputDevice):
    """A pygame/SDL joystick axis, calibrated, with sign, gain and optional dead zone."""

    kind = "joystick"

    def __init__(self, config: JoystickConfig = JoystickConfig(),
                 calibration: Calibration | None = None):
        import pygame

        self.config = config
        self.calibration = calibration or Calibration()
        self._pygame = pygame
        self.joystick = None
        self.instance_id: int | None = None
        self.guid: str | None = None
        pygame.joystick.init()
        self.connect()

    def __getstate__(self) -> dict[str, Any]:
        # SDL handles belong to one process; the copy reopens the stick by its config
        return {k: v for k, v in self.__dict__.items() if k not in ("_pygame", "joystick")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        import pygame

        self.__dict__.update(state)
        self._pygame = pygame
        self.joystick = None
        pygame.joystick.init()
        self.connect()

    def connect(self) -> bool:
        """Open the first (matching) joystick; False when none is there."""
        pg = self._pygame
        for i in range(pg.joystick.get_count()):
            js = pg.joystick.Joystick(i)
            if self.config.name and self.config.name.lower() not in js.get_name().lower():
                continue
            if js.get_numaxes() <= self.config.axis:
                continue
            self.joystick = js
            self.instance_id = js.get_instance_id()
            self.name = js.get_name()
            self.guid = js.get_guid()
            return True
        self.joystick = None
        self.instance_id = None
        return False

    @property
    def connected(self) -> bool:
        return self.joystick is not None

    def require(self, alternative: str = ", or use --input keyboard|mouse|virtual") -> None:
        """Raise :class:`NoJoystickError` unless the stick is connected; ``alternative``
        ends the message with what else the command offers."""
        if not self.connected:
            want = f" matching {self.config.name!r}" if self.config.name else ""
            raise NoJoystickError(f"no joystick{want} with axis {self.config.axis} is connected; "
                                  f"plug one in{alternative}")

    def handle_event(self, event: Any) -> str | None:
        pg = self._pygame
        if event.type == pg.JOYDEVICEREMOVED and event.instance_id == self.instance_id:
            self.joystick = None
            self.instance_id = None
            return "lost"
        if event.type == pg.JOYDEVICEADDED and self.joystick is None:
            self.connect()
        return None

    def raw(self) -> float:
        return float(self.joystick.get_axis(self.config.axis)) if self.joystick else 0.0

    def read(self, preview: np.ndarray, x: float) -> tuple[float, float]:
        raw = self.raw()
        c = self.calibration.normalise(raw, self.config.dead_zone)
        return self.config.sign * self.config.gain * c, raw

    def meta(self) -> dict[str, Any]:
        m = super().meta()
        m.update(name=self.name, guid=self.guid,
                 calibration={**self.calibration.to_dict(), "dead_zone": self.config.dead_zone},
                 axis=self.config.axis, sign=self.config.sign, gain=self.config.gain,
                 dead_zone=self.config.dead_zone, instance_id=self.instance_id)
        return m


class KeyboardInput(InputDevice):
    """Arrow keys (or A/D, W/S): a level in [−1, 1] smoothed with time constant ``tau``.

    Right/up (D/W) push positive, left/down (A/S) negative; key state is tracked from
    KEYDOWN/KEYUP events, so posted events drive it too.
    """

    kind = "keyboard"
    name = "keyboard"

    def __init__(self, config: KeyboardConfig = KeyboardConfig()):
        import pygame

        self.config = config
        self._pg = pygame
        self._plus = {pygame.K_RIGHT, pygame.K_UP, pygame.K_d, pygame.K_w}
        self._minus = {pygame.K_LEFT, pygame.K_DOWN, pygame.K_a, pygame.K_s}
        self._held: set[int] = set()
        self._level = 0.0
        self._alpha = 1.0

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_pg"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        import pygame

        self.__dict__.update(state)
        self._pg = pygame

    def start_run(self, *, condition: Any, fs: float, seed: int) -> None:
        self._level = 0.0
        self._alpha = 1.0 - math.exp(-1.0 / (fs * self.config.tau)) if self.config.tau > 0 else 1.0

    def handle_event(self, event: Any) -> str | None:
        if event.type == self._pg.KEYDOWN:
            self._held.add(event.key)
        elif event.type == self._pg.KEYUP:
            self._held.discard(event.key)
        return None

    def read(self, preview: np.ndarray, x: float) -> tuple[float, float]:
        target = float(bool(self._held & self._plus)) - float(bool(self._held & self._minus))
        self._level += self._alpha * (target - self._level)
        return self.config.gain * self._level, self._level

    def meta(self) -> dict[str, Any]:
        m = super().meta()
        m.update(gain=self.config.gain, tau=self.config.tau)
        return m


class MouseInput(InputDevice):
    """Mouse position along the signal axis, from the window centre (MOUSEMOTION events).

    ``u = gain · offset_px / px_per_inch``; ``raw`` is the offset in px.
    """

    kind = "mouse"
    name = "mouse"

    def __init__(self, config: MouseConfig, *, centre_px: tuple[int, int], px_per_inch: float,
                 horizontal: bool = True):
        import pygame

        self.config = config
        self._pg = pygame
        self.centre = centre_px
        self.px_per_inch = float(px_per_inch)
        self.horizontal = horizontal
        self._offset = 0.0

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_pg"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        import pygame

        self.__dict__.update(state)
        self._pg = pygame

    def handle_event(self, event: Any) -> str | None:
        if event.type == self._pg.MOUSEMOTION:
            x, y = event.pos
            # screen y grows downwards; up is positive
            self._offset = float(x - self.centre[0]) if self.horizontal else float(self.centre[1] - y)
        return None

    def read(self, preview: np.ndarray, x: float) -> tuple[float, float]:
        return self.config.gain * self._offset / self.px_per_inch, self._offset

    def meta(self) -> dict[str, Any]:
        m = super().meta()
        m.update(gain=self.config.gain, px_per_inch=self.px_per_inch)
        return m


class VirtualInput(InputDevice):
    """The virtual operator (:class:`hoid.simulate.StepOperator`) as an input device.

    Parameters
    ----------
    factory : callable
        ``factory(condition, fs, seed) -> (operator, description)``, where ``operator``
        has ``step(preview, x) -> u`` and ``reset()``; see
        :func:`experiment.virtual.make_operator`.
    """

    kind = "virtual"
    name = "virtual operator"
    autonomous = True

    def __init__(self, factory: Callable[..., tuple[Any, dict[str, Any]]]):
        self._factory = factory
        self._op = None
        self._desc: dict[str, Any] = {}

    def start_run(self, *, condition: Any, fs: float, seed: int) -> None:
        self._op, self._desc = self._factory(condition, fs, seed)
        self._step = self._op.step

    def read(self, preview: np.ndarray, x: float) -> tuple[float, float]:
        u = float(self._step(preview, x))
        return u, u

    def meta(self) -> dict[str, Any]:
        m = super().meta()
        m.update(virtual=self._desc)
        return m
