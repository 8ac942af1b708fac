"""Remnant of the virtual operator: noise ratio and the lag of its filter
``H_r = K_r/(1 + T_lr jω)`` (Paper I Eq. 1; Prelim. Eq. 7.2).

The remnant is low-pass filtered Gaussian white noise added to the plant output that
the operator perceives (the filter itself runs in :mod:`hoid.simulate`).  Default lag time constants (Paper I Sec. IV-C, Paper II
Sec. IV-B3): 0.2 s for single-integrator plants, 12 s for double integrators.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping


from hoid.errors import ParameterError

__all__ = ["RemnantSpec", "default_remnant_lag", "DEFAULT_T_LR"]

#: remnant lag time constant T_lr per thesis plant, s (Paper I Sec. IV-C, Paper II
#: Sec. IV-B3); a protocol must give T_lr for any other plant
DEFAULT_T_LR: Mapping[str, float] = MappingProxyType({"SI": 0.2, "DI": 12.0})
#: T_lr used by simulations of the other plants (gain, any transfer function), s: the
#: SI value, a lag far above the crossover region
_OTHER_T_LR = 0.2


def default_remnant_lag(plant_kind: str) -> float:
    """Default remnant lag time constant T_lr (s) for a plant kind."""
    return DEFAULT_T_LR.get(plant_kind, _OTHER_T_LR)


@dataclass(frozen=True)
class RemnantSpec:
    """Requested remnant: noise ratio ``σ²_un/σ²_u`` in [0, 1) and filter lag (s).

    ``T_lr=None`` means the plant's default (:data:`DEFAULT_T_LR`).
    """

    noise_ratio: float
    T_lr: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.noise_ratio < 1.0:
            raise ParameterError(f"noise_ratio={self.noise_ratio!r} must be in [0, 1)")
        if self.T_lr is not None and not self.T_lr >= 0.0:
            raise ParameterError(f"remnant lag T_lr={self.T_lr!r} s must be >= 0")

    def lag_for(self, plant_kind: str) -> float:
        return default_remnant_lag(plant_kind) if self.T_lr is None else float(self.T_lr)
