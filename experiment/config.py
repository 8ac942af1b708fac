"""Local lab configuration: screen geometry, joystick mapping, timing.

Read from a TOML file (``--config PATH``; default ``$MANCTL_EXPERIMENT_CONFIG`` or
``~/.config/manctl/experiment.toml`` when it exists); every key is optional.  A
protocol's ``display`` table may set the same display keys; the local file wins, because
it describes the actual screen.

.. code-block:: toml

    [display]
    index = 0                 # which display (monitor) the window opens on; see
                              # `python -m experiment devices`
    width_px = 1280           # window size; fullscreen uses the desktop size
    height_px = 800
    fullscreen = false
    screen_width_in = 20.0    # physical width of the visible area, inch -> px per inch
    orientation = "up"        # time axis of the preview: "up" or "right"
    time_scale_in_per_s = 2.0 # display inch per second of preview
    refresh_hz = 0            # 0: ask the display (60 Hz when it cannot tell)
    vsync = true              # flips wait for the refresh where the driver syncs them

    [joystick]
    axis = 0
    sign = 1                  # +1 or -1
    gain = 1.0                # inch of u per full calibrated deflection
    dead_zone = 0.0           # fraction of full deflection, default none
    name = ""                 # substring of the device name to pick; "" = first

    [keyboard]
    gain = 1.0                # inch of u with the key held
    tau = 0.1                 # s, first-order smoothing of the key level

    [mouse]
    gain = 1.0                # inch of u per inch of mouse travel on the screen

    [console]
    researcher = "screen"     # where the researcher's screens go: "screen" (the
                              # subject's window) or "terminal" (the terminal that
                              # started the session; the subject sees "please wait")

    [lsl]
    enabled = false           # Lab Streaming Layer outlets (pip install "manctl[lsl]";
                              # --lsl turns them on too); see docs/experiment.md
    prefix = "manctl"         # stream names: <prefix>-markers, <prefix>-signal
    record = []               # names (glob patterns) of other streams recorded into a
                              # Parquet sidecar per run, e.g. ["EMG*"]
    wait_s = 0.0              # s to wait at the start for a recorder to take the marker stream

    [timing]
    spin_s = 0.0005           # last part of each control-step wait spent spinning
    priority = "fifo"         # SCHED_FIFO real-time priority for the control thread
                              # during runs (needs rtprio rights; refused -> "normal", recorded)
    max_repeats = 3           # runs of one condition repeated for timing before the
                              # researcher decides (repeat again or quit)

Types are checked strictly: booleans must be TOML booleans (``true``/``false``, not
``"no"`` or ``0``), integers must be TOML integers (``1920``, not ``1920.7`` or
``"1920"``), numbers may be integers or floats.  A wrong key or value is refused with
one line naming the file, the key, the value and what is allowed (:class:`ConfigError`,
exit status 3: an invalid input file).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from hoid.errors import DataError, ParameterError
from hoid.tomlfile import read_toml

__all__ = ["DisplayConfig", "JoystickConfig", "KeyboardConfig", "MouseConfig", "ConsoleConfig",
           "LslConfig", "LocalConfig", "load_config", "ConfigError", "CONSOLES"]

#: where the researcher's screens (decisions, menus) are shown
CONSOLES = ("screen", "terminal")

# what each key's TOML value must be; "number" takes an integer or a float
_KINDS = {"index": "int", "width_px": "int", "height_px": "int", "fullscreen": "bool",
          "screen_width_in": "number", "orientation": "str", "time_scale_in_per_s": "number",
          "refresh_hz": "number", "axis": "int", "sign": "int", "gain": "number",
          "dead_zone": "number", "name": "str", "tau": "number", "researcher": "str",
          "spin_s": "number", "priority": "str", "enabled": "bool", "prefix": "str",
          "record": "list", "wait_s": "number", "max_repeats": "int", "vsync": "bool"}
#: the upper bound of every numeric key (highest magnitude, unit): far beyond any lab's
#: screen or device, low enough that a window, a buffer or a wait stays bounded (the
#: lower bounds and the allowed sets are each table's own checks)
RANGES = {"index": (64, ""), "width_px": (16384, "px"), "height_px": (16384, "px"),
          "screen_width_in": (1000, "inch"), "time_scale_in_per_s": (1000, "inch/s"),
          "refresh_hz": (1000, "Hz"), "axis": (64, ""), "gain": (1000, "inch"),
          "tau": (60, "s"), "spin_s": (0.1, "s")}
_ALLOWED = {"int": "an integer (e.g. 1920; not 1920.7 or \"1920\")",
            "bool": "true or false (a TOML boolean; not \"no\", \"yes\", 0 or 1)",
            "number": "a finite number (e.g. 20.9)", "str": "a string",
            "list": "a list of strings (e.g. [\"EMG*\"])"}


def _typed(where: str, key: str, value: Any) -> Any:
    """``value`` if it has the TOML type ``key`` needs, else one-line ParameterError."""
    kind = _KINDS[key]
    ok = {"int": isinstance(value, int) and not isinstance(value, bool),
          "bool": isinstance(value, bool),
          "number": (isinstance(value, (int, float)) and not isinstance(value, bool)
                     and math.isfinite(value)),
          "str": isinstance(value, str),
          "list": isinstance(value, list) and all(isinstance(v, str) for v in value)}[kind]
    if not ok:
        raise ParameterError(f"{where}: {key}={value!r} is invalid; allowed: {_ALLOWED[kind]}")
    if key in RANGES:
        hi, unit = RANGES[key]
        if abs(value) > hi:
            raise ParameterError(f"{where}: {key}={value!r} is out of range; allowed: at "
                                 f"most {hi:g} {unit}".rstrip())
    return float(value) if kind == "number" else value


@dataclass(frozen=True)
class DisplayConfig:
    """The subject's display: size, physical width, which monitor, preview axis."""

    width_px: int = 1280
    height_px: int = 800
    fullscreen: bool = False
    screen_width_in: float = 20.0
    orientation: str = "up"
    time_scale_in_per_s: float = 2.0
    refresh_hz: float = 0.0
    index: int = 0
    vsync: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.vsync, bool):
            raise ParameterError(f"[display] vsync={self.vsync!r} is invalid; allowed: true, false")
        if self.orientation not in ("up", "right"):
            raise ParameterError(f"[display] orientation={self.orientation!r} is invalid; "
                                 "allowed: 'up', 'right'")
        for k in ("width_px", "height_px", "screen_width_in", "time_scale_in_per_s"):
            if not getattr(self, k) > 0:
                raise ParameterError(f"[display] {k}={getattr(self, k)!r} is invalid; "
                                     "allowed: > 0")
        if self.refresh_hz < 0:
            raise ParameterError(f"[display] refresh_hz={self.refresh_hz!r} is invalid; "
                                 "allowed: >= 0 (0 asks the display)")
        if self.index < 0:
            raise ParameterError(f"[display] index={self.index!r} is invalid; allowed: >= 0 "
                                 "(`python -m experiment devices` lists the displays)")

    @property
    def px_per_inch(self) -> float:
        return self.width_px / self.screen_width_in


@dataclass(frozen=True)
class JoystickConfig:
    """Which joystick and axis, and how its deflection becomes u."""

    axis: int = 0
    sign: int = 1
    gain: float = 1.0
    dead_zone: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if self.sign not in (1, -1):
            raise ParameterError(f"[joystick] sign={self.sign!r} is invalid; allowed: 1, -1")
        if not 0 <= self.dead_zone < 1:
            raise ParameterError(f"[joystick] dead_zone={self.dead_zone!r} is invalid; "
                                 "allowed: 0 <= dead_zone < 1 (fraction of full deflection)")
        if self.axis < 0:
            raise ParameterError(f"[joystick] axis={self.axis!r} is invalid; allowed: >= 0")


@dataclass(frozen=True)
class KeyboardConfig:
    gain: float = 1.0
    tau: float = 0.1


@dataclass(frozen=True)
class MouseConfig:
    gain: float = 1.0


@dataclass(frozen=True)
class ConsoleConfig:
    """Where the researcher's screens go: the subject's window or the terminal."""

    researcher: str = "screen"

    def __post_init__(self) -> None:
        if self.researcher not in CONSOLES:
            raise ParameterError(f"[console] researcher={self.researcher!r} is invalid; "
                                 f"allowed: {', '.join(map(repr, CONSOLES))}")


@dataclass(frozen=True)
class LslConfig:
    """Lab Streaming Layer outlets and inlet recording (:mod:`experiment.lsl`)."""

    enabled: bool = False
    prefix: str = "manctl"
    record: tuple[str, ...] = ()
    wait_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.prefix, str) or not self.prefix or not all(
                c.isalnum() or c in "-_." for c in self.prefix):
            raise ParameterError(f"[lsl] prefix={self.prefix!r} is invalid; allowed: letters, "
                                 "digits, '-', '_', '.'")
        rec = self.record
        if not isinstance(rec, (list, tuple)) or not all(isinstance(r, str) and r for r in rec):
            raise ParameterError(f"[lsl] record={rec!r} is invalid; allowed: a list of stream "
                                 "names or glob patterns, e.g. [\"EMG*\"]")
        object.__setattr__(self, "record", tuple(rec))
        if not 0 <= self.wait_s <= 600:
            raise ParameterError(f"[lsl] wait_s={self.wait_s!r} is invalid; allowed: 0 to 600 s")


@dataclass(frozen=True)
class LocalConfig:
    display: DisplayConfig = field(default_factory=DisplayConfig)
    joystick: JoystickConfig = field(default_factory=JoystickConfig)
    keyboard: KeyboardConfig = field(default_factory=KeyboardConfig)
    mouse: MouseConfig = field(default_factory=MouseConfig)
    console: ConsoleConfig = field(default_factory=ConsoleConfig)
    lsl: LslConfig = field(default_factory=LslConfig)
    spin_s: float = 0.0005
    priority: str = "fifo"  # measured: 0 missed steps vs 12 at "normal" (docs/benchmarks.md)
    max_repeats: int = 3  # timing repeats per condition before the researcher decides
    source: str | None = None

    @property
    def physical(self) -> bool:
        """Whether a lab config file gave the display geometry (else scaling is assumed)."""
        return self.source is not None


class ConfigError(DataError):
    """The lab config file, one of its keys or values is invalid (an input file: exit
    status 3, :data:`hoid.exitcodes.ExitCode.DATA`)."""


_TABLES = ("display", "joystick", "keyboard", "mouse", "console", "lsl", "timing")


def _section(cls, table: Any, where: str, file: str):
    if not isinstance(table, Mapping):
        raise ParameterError(f"{where} = {table!r} is invalid; allowed: a table")
    known = [f.name for f in fields(cls)]
    kw = {}
    for k, v in table.items():
        if k not in known:
            raise ParameterError(f"{where}: unknown key {k!r}; allowed: {', '.join(known)}")
        kw[k] = _typed(where, k, v)
    try:
        return cls(**kw)
    except ParameterError as exc:
        raise ParameterError(f"{file}: {exc}") from None


def load_config(path: str | os.PathLike | None = None,
                protocol_display: Mapping[str, Any] | None = None) -> LocalConfig:
    """Load the local configuration (see the module docstring for the keys).

    Parameters
    ----------
    path : path-like, optional
        TOML file; ``None`` looks for ``$MANCTL_EXPERIMENT_CONFIG`` then
        ``~/.config/manctl/experiment.toml`` and uses the defaults when neither exists.
    protocol_display : mapping, optional
        The protocol's display table (overridden by the local file).

    Raises
    ------
    ConfigError
        One line naming the file, the key, the value and what is allowed.
    """
    try:
        return _load_config(path, protocol_display)
    except ParameterError as exc:  # the values' own checks: here they are a file's
        raise ConfigError(str(exc)) from None


def _load_config(path: str | os.PathLike | None,
                 protocol_display: Mapping[str, Any] | None) -> LocalConfig:
    data: dict[str, Any] = {}
    source = None
    if path is None:
        env = os.environ.get("MANCTL_EXPERIMENT_CONFIG")
        cand = Path(env) if env else Path.home() / ".config" / "manctl" / "experiment.toml"
        path = cand if cand.is_file() else None
        if env and path is None:
            raise ParameterError(f"MANCTL_EXPERIMENT_CONFIG={env!r}: no such file")
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ParameterError(f"config file {p} does not exist")
        data, _ = read_toml(p, what="config file", error=ParameterError)
        source = str(p)
    file = source or "config"
    unknown = [k for k in data if k not in _TABLES]
    if unknown:
        raise ParameterError(f"{file}: unknown table(s) {', '.join(map(repr, unknown))}; "
                             f"allowed: {', '.join(_TABLES)}")
    known = {f.name for f in fields(DisplayConfig)}
    # the protocol's display table may hold keys for other software: take what we know
    disp = {k: v for k, v in dict(protocol_display or {}).items() if k in known}
    if not isinstance(data.get("display", {}), Mapping):
        raise ParameterError(f"{file} [display] = {data['display']!r} is invalid; allowed: a table")
    disp.update(data.get("display", {}))
    cfg = LocalConfig(
        display=_section(DisplayConfig, disp, f"{file} [display]", file),
        joystick=_section(JoystickConfig, data.get("joystick", {}), f"{file} [joystick]", file),
        keyboard=_section(KeyboardConfig, data.get("keyboard", {}), f"{file} [keyboard]", file),
        mouse=_section(MouseConfig, data.get("mouse", {}), f"{file} [mouse]", file),
        console=_section(ConsoleConfig, data.get("console", {}), f"{file} [console]", file),
        lsl=_section(LslConfig, data.get("lsl", {}), f"{file} [lsl]", file),
        source=source,
    )
    timing = data.get("timing", {})
    where = f"{file} [timing]"
    if not isinstance(timing, Mapping):
        raise ParameterError(f"{where} = {timing!r} is invalid; allowed: a table")
    bad = [k for k in timing if k not in ("spin_s", "priority", "max_repeats")]
    if bad:
        raise ParameterError(f"{where}: unknown key {bad[0]!r}; allowed: spin_s, priority, "
                             "max_repeats")
    reps = _typed(where, "max_repeats", timing["max_repeats"]) if "max_repeats" in timing \
        else cfg.max_repeats
    if reps < 1:
        raise ParameterError(f"{where}: max_repeats={reps!r} is invalid; allowed: an integer >= 1")
    spin = _typed(where, "spin_s", timing["spin_s"]) if "spin_s" in timing else cfg.spin_s
    if not 0 <= spin < 0.01:
        raise ParameterError(f"{where}: spin_s={spin!r} is invalid; allowed: 0 <= spin_s < 0.01 "
                             "(s of each 10 ms step)")
    prio = _typed(where, "priority", timing["priority"]) if "priority" in timing else cfg.priority
    if prio not in ("normal", "fifo"):
        raise ParameterError(f"{where}: priority={prio!r} is invalid; allowed: 'normal', 'fifo'")
    return replace(cfg, spin_s=spin, priority=prio, max_repeats=reps)
