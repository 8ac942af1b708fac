"""Controlled elements (plants): gain, single and double integrator, any proper rational
transfer function; frequency response and exact zero-order-hold discretisation."""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, Mapping

import numpy as np

from hoid.errors import ParameterError, check_option
from hoid.models.statespace import DiscreteStateSpace, foh, tf_to_ss, zoh

__all__ = [
    "ControlledElement",
    "DiscreteStateSpace",
    "gain",
    "single_integrator",
    "double_integrator",
    "transfer_function",
    "from_spec",
    "PLANT_KINDS",
    "OPERATOR_PLANT_KINDS",
    "PLANT_GAIN",
]

PlantKind = Literal["gain", "SI", "DI", "tf"]
PLANT_KINDS: tuple[str, ...] = ("gain", "SI", "DI", "tf")
#: the standard plants, each with its own operator equalisation (gain plant: lag; SI:
#: gain; DI: lead; Paper I Sec. II-A) and so its own model and parameter set
OPERATOR_PLANT_KINDS: tuple[str, ...] = ("gain", "SI", "DI")
#: Plant gains of the thesis' simulations: SI 1.5/s; DI 5/s² (App. Table 5.1, the
#: preliminary report, van der El et al.); Paper I Table III and Paper II Table II print
#: 1.5 for DI (data/README.md, "Known inconsistencies")
PLANT_GAIN: Mapping[str, float] = MappingProxyType({"SI": 1.5, "DI": 5.0})


@dataclass(frozen=True)
class ControlledElement:
    """A SISO controlled element ``H_ce(s) = num(s)/den(s)``.

    Parameters
    ----------
    num, den : tuple of float
        Polynomial coefficients, highest power of s first.  Must be proper
        (``len(num) <= len(den)``).
    kind : {"gain", "SI", "DI", "tf"}
        Which standard element this is; it selects the operator's equalisation.
    K : float
        Plant gain for the standard kinds (``num[-1]``), for information.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    kind: PlantKind = "tf"
    K: float = field(default=1.0)

    def __post_init__(self) -> None:
        num = tuple(float(c) for c in np.atleast_1d(self.num))
        den = tuple(float(c) for c in np.atleast_1d(self.den))
        # strip leading zeros
        while len(num) > 1 and num[0] == 0.0:
            num = num[1:]
        while len(den) > 1 and den[0] == 0.0:
            den = den[1:]
        if not den or den[0] == 0.0:
            raise ParameterError(f"plant denominator {den!r} must have a non-zero leading coefficient")
        if len(num) > len(den):
            raise ParameterError(
                f"plant num={num!r}, den={den!r} is improper; numerator degree must not exceed "
                "denominator degree")
        if not all(np.isfinite(num)) or not all(np.isfinite(den)):
            raise ParameterError(f"plant coefficients must be finite, got num={num!r}, den={den!r}")
        check_option("plant kind", self.kind, PLANT_KINDS)
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)

    # ------------------------------------------------------------------ responses
    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response ``H_ce(jω)``; ``omega`` in rad/s, any shape."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    @property
    def order(self) -> int:
        """Number of states of the minimal realisation."""
        return len(self.den) - 1

    def state_space(self):
        """Continuous state space (A, B, C, D), controllable canonical form."""
        return tf_to_ss(self.num, self.den)

    def zoh(self, dt: float) -> DiscreteStateSpace:
        """Exact zero-order-hold discretisation for step ``dt`` (s).

        Exact for an input held constant over each step, as a sampled joystick is.
        """
        if not dt > 0:
            raise ParameterError(f"discretisation step dt={dt!r} s must be > 0")
        return zoh(*self.state_space(), dt)

    def foh(self, dt: float) -> DiscreteStateSpace:
        """Exact first-order-hold discretisation (input linear between samples)."""
        if not dt > 0:
            raise ParameterError(f"discretisation step dt={dt!r} s must be > 0")
        return foh(*self.state_space(), dt)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (used in run-file and frequency-data metadata)."""
        return {"kind": self.kind, "K": self.K, "num": list(self.num), "den": list(self.den)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ControlledElement":
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(tuple(d["num"]), tuple(d["den"]), d.get("kind", "tf"), float(d.get("K", 1.0)))
        except KeyError as exc:
            raise ParameterError(f"plant description {dict(d)!r} lacks key {exc.args[0]!r}") from None

    def describe(self) -> str:
        """Short human-readable form, e.g. ``1.5/s``."""
        if self.kind == "gain":
            return f"{self.K:g}"
        if self.kind == "SI":
            return f"{self.K:g}/s"
        if self.kind == "DI":
            return f"{self.K:g}/s^2"
        return f"({' '.join(f'{c:g}' for c in self.num)})/({' '.join(f'{c:g}' for c in self.den)})"


def _check_gain(K: float) -> float:
    K = float(K)
    if not np.isfinite(K) or K == 0.0:
        raise ParameterError(f"plant gain K={K!r} must be finite and non-zero")
    return K


def gain(K: float = 1.0) -> ControlledElement:
    """Gain (position-control) plant ``K``."""
    K = _check_gain(K)
    return ControlledElement((K,), (1.0,), "gain", K)


def single_integrator(K: float = PLANT_GAIN["SI"]) -> ControlledElement:
    """Single-integrator (rate-control) plant ``K/s``."""
    K = _check_gain(K)
    return ControlledElement((K,), (1.0, 0.0), "SI", K)


def double_integrator(K: float = PLANT_GAIN["DI"]) -> ControlledElement:
    """Double-integrator (acceleration-control) plant ``K/s²``."""
    K = _check_gain(K)
    return ControlledElement((K,), (1.0, 0.0, 0.0), "DI", K)


def transfer_function(num, den) -> ControlledElement:
    """Any proper rational plant ``num(s)/den(s)`` (coefficients highest power first)."""
    return ControlledElement(tuple(np.atleast_1d(num)), tuple(np.atleast_1d(den)), "tf", 1.0)


_FACTORIES = dict(zip(OPERATOR_PLANT_KINDS, (gain, single_integrator, double_integrator)))


def from_spec(spec: str | Mapping[str, Any], K: float | None = None) -> ControlledElement:
    """Build a plant from a short specification.

    Parameters
    ----------
    spec : str or mapping
        ``"gain"``, ``"SI"`` or ``"DI"`` (with ``K``), or a mapping with ``type``
        (or ``kind``) and ``gain``/``K``, or with ``num`` and ``den`` for any transfer
        function.
    K : float, optional
        Gain for the string form.

    Raises
    ------
    ParameterError
        Unknown plant type or bad coefficients.
    """
    if isinstance(spec, str):
        if spec not in _FACTORIES:
            raise ParameterError(f"unknown plant {spec!r}; choose one of gain, SI, DI or give num/den")
        return _FACTORIES[spec](K) if K is not None else _FACTORIES[spec]()
    spec = dict(spec)
    kind = spec.get("type", spec.get("kind"))
    if "num" in spec and "den" in spec and kind in (None, "tf"):
        return transfer_function(spec["num"], spec["den"])
    if kind not in _FACTORIES:
        raise ParameterError(
            f"unknown plant type {kind!r}; choose one of gain, SI, DI, or tf with num and den")
    k = spec.get("gain", spec.get("K"))
    if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float))
                          or not math.isfinite(k)):
        raise ParameterError(f"plant gain = {k!r}; allowed: a finite number")
    return _FACTORIES[kind](k) if k is not None else _FACTORIES[kind]()
