"""Human-operator models for preview, pursuit and compensatory tracking.

Two model forms (Bentinck 2020; van der El et al. 2016):

* :class:`VanDerElModel` — the full TX preview model (Prelim. Eqs. 6.5–6.7) with far-
  and near-viewpoint responses::

      H_ot = [H_of·H_oe*·e^{jωτ_f} + H_on·e^{jωτ_n}]·H_nms·e^{−jωτ_v}
      H_ox = H_oe*·H_nms·e^{−jωτ_v}
      H_of = K_f/(1 + T_lf jω),  H_oe* = K_e (1 + T_Le jω)/(1 + T_le jω),
      H_on = K_n jω/(1 + T_ln jω),  H_nms = ω_nms²/((jω)² + 2ζ_nms ω_nms jω + ω_nms²)

* :class:`PreviewModel` — the reduced prefilter form used for identification (Paper I
  Sec. II-A, Fig. 2; Prelim. Eqs. 6.18–6.26): the near viewpoint is dropped and
  ``H_op = K_f/(1 + T_lf jω)·e^{jωτ_f}``, ``H_oe = H_oe*·H_nms·e^{−jωτ_v}``,
  ``H_ot = H_op·H_oe``, ``H_ox = H_oe``, with the equalisation following the plant:
  gain plant → lag ``K_e/(1 + T_le jω)``; SI → gain ``K_e``; DI → lead
  ``K_e(1 + T_Le jω)``.  Pursuit is τ_f = T_lf = 0 (``H_op = K_f``); the compensatory
  case has ``H_op = 1`` so that ``H_ot = H_ox`` (McRuer's crossover model).

All response functions are pure functions of ``omega`` (rad/s) and a parameter set, and
broadcast: ``theta`` may be an array of shape ``(..., n_par)`` (last axis ordered as
``model.names``) or a mapping name → scalar/array; the result has shape
``(..., n_omega)``.
"""

from __future__ import annotations

import abc
import functools
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal, Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError, check_option
from hoid.models.parameters import PARAMETER_NAMES, PARAMETER_TEXT

__all__ = [
    "PARAMETERS",
    "ParameterInfo",
    "ParameterSpec",
    "PreviewModel",
    "VanDerElModel",
    "nms_response",
    "model_for_plant",
]


@dataclass(frozen=True)
class ParameterInfo:
    """Unit, identification bounds and a typical value of one operator parameter."""

    name: str
    unit: str
    lower: float
    upper: float
    typical: float
    description: str


#: bounds of the parameters that Paper II Table III does not bound: T_le (gain-plant lag)
#: and the near viewpoint; wide, documented choices
_UNTABLED_BOUNDS: dict[str, tuple[float, float]] = {
    "T_le": (0.05, 3.0), "K_n": (0.0, 2.0), "tau_n": (0.0, 2.0), "T_ln": (0.0, 2.0)}


@functools.cache
def _parameters() -> Mapping[str, ParameterInfo]:
    # Bounds: Paper II Table III (data/reference/paper2_table3.toml, the table the SSID
    # candidate pool is built from too), else _UNTABLED_BOUNDS
    from hoid.reference import limits

    table = limits("paper2_table3")
    bounds = {**_UNTABLED_BOUNDS, **{k: (float(a), float(b)) for k, (a, b) in table.items()}}
    return MappingProxyType({n: ParameterInfo(n, u, *bounds[n], t, d) for n, u, t, d in PARAMETER_TEXT})


def __getattr__(name: str):
    # PARAMETERS (name -> ParameterInfo) reads the Table III bounds on first use, never
    # at import (PEP 562)
    if name == "PARAMETERS":
        return _parameters()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class ParameterSpec:
    """Names, units, bounds and typical values of a model's parameter vector."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    typical: tuple[float, ...]

    @classmethod
    def of(cls, names: Sequence[str]) -> "ParameterSpec":
        return _spec_of(tuple(names))

    @classmethod
    def _build(cls, names: tuple[str, ...]) -> "ParameterSpec":
        info = [_parameters()[n] for n in names]
        return cls(tuple(names), tuple(i.unit for i in info), tuple(i.lower for i in info),
                   tuple(i.upper for i in info), tuple(i.typical for i in info))

    def with_bounds(self, bounds: Mapping[str, tuple[float, float]]) -> "ParameterSpec":
        """A copy with some bounds replaced (``{name: (lower, upper)}``)."""
        lo, up = list(self.lower), list(self.upper)
        for name, (a, b) in bounds.items():
            if name not in self.names:
                raise ParameterError(f"bounds given for {name!r}, which is not a parameter of "
                                     f"this model; parameters: {', '.join(self.names)}")
            if not a < b:
                raise ParameterError(f"bounds of {name!r} must satisfy lower < upper, got ({a}, {b})")
            i = self.names.index(name)
            lo[i], up[i] = float(a), float(b)
        return ParameterSpec(self.names, self.units, tuple(lo), tuple(up), self.typical)

    @property
    def bounds(self) -> np.ndarray:
        """Array of shape (n_par, 2) with lower and upper bounds."""
        return np.column_stack([self.lower, self.upper])

    def __len__(self) -> int:
        return len(self.names)


@functools.cache
def _spec_of(names: tuple[str, ...]) -> ParameterSpec:
    return ParameterSpec._build(names)


def nms_response(omega: np.ndarray, omega_nms, zeta_nms) -> np.ndarray:
    """Neuromuscular second-order low-pass ``ω_nms²/((jω)² + 2ζ ω_nms jω + ω_nms²)``."""
    s = 1j * omega
    return omega_nms**2 / (s * s + 2.0 * zeta_nms * omega_nms * s + omega_nms**2)


class _Model(abc.ABC):
    """Shared machinery: parameter handling and broadcasting."""

    names: tuple[str, ...]
    spec: ParameterSpec

    def _params(self, theta) -> dict[str, np.ndarray]:
        """Parameter name → array broadcastable against omega on the last axis."""
        if isinstance(theta, Mapping):
            missing = [n for n in self.names if n not in theta]
            if missing:
                raise ParameterError(
                    f"parameter set lacks {', '.join(missing)}; {type(self).__name__}"
                    f"({self.label}) needs {', '.join(self.names)}")
            return {n: np.asarray(theta[n], dtype=float)[..., None] for n in self.names}
        arr = np.asarray(theta, dtype=float)
        if arr.shape[-1:] != (len(self.names),):
            raise ParameterError(
                f"parameter vector has shape {arr.shape}; its last axis must have length "
                f"{len(self.names)} ({', '.join(self.names)})")
        return {n: arr[..., i, None] for i, n in enumerate(self.names)}

    def vector(self, mapping: Mapping[str, float]) -> np.ndarray:
        """Parameter vector in the order of :attr:`names` from a mapping."""
        p = self._params(mapping)
        return np.array([float(np.squeeze(p[n])) for n in self.names])

    def mapping(self, vector) -> dict[str, float]:
        """Mapping name → float from a parameter vector."""
        v = np.asarray(vector, dtype=float)
        if v.shape != (len(self.names),):
            raise ParameterError(f"expected a vector of {len(self.names)} parameters "
                                 f"({', '.join(self.names)}), got shape {v.shape}")
        return {n: float(x) for n, x in zip(self.names, v)}

    @abc.abstractmethod
    def H_ot(self, omega, theta) -> np.ndarray:
        """Response to the target."""

    @abc.abstractmethod
    def H_ox(self, omega, theta) -> np.ndarray:
        """Response to the plant output."""


Equalisation = Literal["gain", "SI", "DI"]
Display = Literal["preview", "pursuit", "compensatory"]
_EQ_NAMES = {"gain": ("K_e", "T_le"), "SI": ("K_e",), "DI": ("K_e", "T_Le")}
_DISPLAY_NAMES = {"preview": ("K_f", "tau_f", "T_lf"), "pursuit": ("K_f",), "compensatory": ()}


class PreviewModel(_Model):
    """Reduced prefilter preview model (Paper I Fig. 2; Prelim. Eqs. 6.18–6.26).

    Parameters
    ----------
    equalisation : {"gain", "SI", "DI"}
        Equalisation form, following the plant kind.
    display : {"preview", "pursuit", "compensatory"}
        ``preview``: full prefilter; ``pursuit``: ``H_op = K_f``; ``compensatory``:
        ``H_op = 1`` (the operator sees only the error).

    Examples
    --------
    >>> m = PreviewModel("SI")
    >>> m.names
    ('K_e', 'tau_v', 'omega_nms', 'zeta_nms', 'K_f', 'tau_f', 'T_lf')
    """

    def __init__(self, equalisation: Equalisation = "SI", display: Display = "preview") -> None:
        check_option("equalisation", equalisation, _EQ_NAMES)
        check_option("display", display, _DISPLAY_NAMES)
        self.equalisation = equalisation
        self.display = display
        self.names = _EQ_NAMES[equalisation] + ("tau_v", "omega_nms", "zeta_nms") + _DISPLAY_NAMES[display]

    @property
    def spec(self) -> ParameterSpec:
        """Names, units, bounds (Paper II Table III) and typical values of the parameters."""
        return ParameterSpec.of(self.names)

    @property
    def label(self) -> str:
        return f"{self.equalisation}, {self.display}"

    def __repr__(self) -> str:
        return f"PreviewModel({self.equalisation!r}, {self.display!r})"

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, PreviewModel) and other.equalisation == self.equalisation
                and other.display == self.display)

    def __hash__(self) -> int:
        return hash((self.equalisation, self.display))

    # ---------------------------------------------------------------- components
    def H_eq(self, omega, theta) -> np.ndarray:
        """Equalisation ``H_oe*(jω)``."""
        p = self._params(theta)
        s = 1j * np.asarray(omega, dtype=float)
        if self.equalisation == "SI":
            return p["K_e"] * np.ones_like(s)
        if self.equalisation == "DI":
            return p["K_e"] * (1.0 + p["T_Le"] * s)
        return p["K_e"] / (1.0 + p["T_le"] * s)

    def H_op(self, omega, theta) -> np.ndarray:
        """Prefilter ``H_op(jω) = K_f/(1 + T_lf jω)·e^{jωτ_f}`` (1 for compensatory)."""
        p = self._params(theta)
        omega = np.asarray(omega, dtype=float)
        s = 1j * omega
        if self.display == "compensatory":
            return np.ones(np.broadcast_shapes(omega.shape, p["K_e"].shape), dtype=complex)
        if self.display == "pursuit":
            return p["K_f"] * np.ones_like(s)
        return p["K_f"] / (1.0 + p["T_lf"] * s) * np.exp(s * p["tau_f"])

    def H_oe(self, omega, theta) -> np.ndarray:
        """Compensatory part ``H_oe = H_oe*·H_nms·e^{−jωτ_v}`` (= ``H_ox``)."""
        p = self._params(theta)
        omega = np.asarray(omega, dtype=float)
        return (self.H_eq(omega, theta) * nms_response(omega, p["omega_nms"], p["zeta_nms"])
                * np.exp(-1j * omega * p["tau_v"]))

    # ---------------------------------------------------------------- TX form
    def H_ox(self, omega, theta) -> np.ndarray:
        """Response to the plant output, ``U/(−X)``."""
        return self.H_oe(omega, theta)

    def H_ot(self, omega, theta) -> np.ndarray:
        """Response to the target, ``H_op·H_oe``."""
        return self.H_op(omega, theta) * self.H_oe(omega, theta)

    def typical(self) -> dict[str, float]:
        """Typical parameter values (a mapping)."""
        return dict(zip(self.names, self.spec.typical))

    def full_parameters(self, theta) -> dict[str, float]:
        """All twelve van der El parameters equivalent to ``theta`` (for simulation)."""
        p = {n: float(np.squeeze(v)) for n, v in self._params(theta).items()}
        out = {"K_e": p["K_e"], "T_Le": p.get("T_Le", 0.0), "T_le": p.get("T_le", 0.0),
               "tau_v": p["tau_v"], "omega_nms": p["omega_nms"], "zeta_nms": p["zeta_nms"],
               "K_n": 0.0, "tau_n": 0.0, "T_ln": 0.0}
        if self.display == "compensatory":
            out.update(K_f=1.0, tau_f=0.0, T_lf=0.0)
        elif self.display == "pursuit":
            out.update(K_f=p["K_f"], tau_f=0.0, T_lf=0.0)
        else:
            out.update(K_f=p["K_f"], tau_f=p["tau_f"], T_lf=p["T_lf"])
        return out


class VanDerElModel(_Model):
    """Full van der El et al. (2016) preview model (Prelim. Eqs. 6.5–6.7).

    Parameters are ``K_e, T_Le, T_le, tau_v, omega_nms, zeta_nms, K_f, tau_f, T_lf,
    K_n, tau_n, T_ln``; set the equalisation constants that do not apply to the plant
    to 0 (McRuer: T_Le only for DI, T_le only for a gain plant).
    """

    names = PARAMETER_NAMES
    label = "full"

    @property
    def spec(self) -> ParameterSpec:
        """Names, units, bounds (Paper II Table III) and typical values of the parameters."""
        return ParameterSpec.of(self.names)

    def __repr__(self) -> str:
        return "VanDerElModel()"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, VanDerElModel)

    def __hash__(self) -> int:
        return hash("VanDerElModel")

    def _parts(self, omega, theta):
        p = self._params(theta)
        omega = np.asarray(omega, dtype=float)
        s = 1j * omega
        H_eq = p["K_e"] * (1.0 + p["T_Le"] * s) / (1.0 + p["T_le"] * s)
        H_nd = nms_response(omega, p["omega_nms"], p["zeta_nms"]) * np.exp(-s * p["tau_v"])
        H_of = p["K_f"] / (1.0 + p["T_lf"] * s)
        H_on = p["K_n"] * s / (1.0 + p["T_ln"] * s)
        return p, s, H_eq, H_nd, H_of, H_on

    def H_ot(self, omega, theta) -> np.ndarray:
        p, s, H_eq, H_nd, H_of, H_on = self._parts(omega, theta)
        return (H_of * H_eq * np.exp(s * p["tau_f"]) + H_on * np.exp(s * p["tau_n"])) * H_nd

    def H_ox(self, omega, theta) -> np.ndarray:
        _, _, H_eq, H_nd, _, _ = self._parts(omega, theta)
        return H_eq * H_nd

    def full_parameters(self, theta) -> dict[str, float]:
        return {n: float(np.squeeze(v)) for n, v in self._params(theta).items()}


def model_for_plant(plant_kind: str, preview_time: float | None = None,
                    display: Display | None = None) -> PreviewModel:
    """The reduced model whose equalisation matches ``plant_kind`` ("gain", "SI", "DI").

    ``display`` defaults to ``"preview"`` for ``preview_time > 0`` and ``"pursuit"`` for
    ``preview_time == 0``.
    """
    check_option("plant_kind", plant_kind, _EQ_NAMES)
    if display is None:
        display = "pursuit" if preview_time is not None and preview_time == 0 else "preview"
    return PreviewModel(plant_kind, display)
