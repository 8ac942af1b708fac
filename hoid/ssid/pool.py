"""Candidate pools of the preview-model SSID (Paper I Sec. III-C, Eqs. 20–21, Table IV;
Paper II Table III; App. Table 2.1).

A pool is a Cartesian grid, one sorted vector per model parameter.  It is described,
never materialised: the search kernels decode entries from a flat index.

Ordering (the canonical flat index used for tie-breaking and in results)::

    feedback index  = C-order over FEEDBACK_NAMES[kind]  (K_e, [T_Le|T_le], tau_v,
                      omega_nms, zeta_nms)
    entry index     = feedback index * n(T_lf) + index(T_lf)

The feedforward-delay pool Ψ is the τ_f grid.  Pursuit has neither T_lf nor τ_f
(one prefilter "value", ψ = 0).

Defaults equal Paper II Table III (limits, and the step counts of the full pool) and
Paper I Table IV / App. Table 2.1 (initial step counts n_θ,1, multiplied by the density
d_CP, Eq. 20).  The T_lf lower limit is 0.1 s (Paper II Table III, App. Table 2.1);
Paper I Table IV prints 0, which makes ω_lf = 1/T_lf infinite.  The gain plant's lag
T_le has no limits in the thesis, so it must be given explicitly.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hoid.errors import DataError, ParameterError, check_option
from hoid.identify.bounds import MAX_POOL_DENSITY
from hoid.models.parameters import PARAMETER_UNITS

__all__ = [
    "DEFAULT_LIMITS",
    "FULL_STEPS",
    "INITIAL_STEPS",
    "FEEDBACK_NAMES",
    "CandidatePool",
    "grid",
]

@functools.cache
def _reference_defaults():
    """Defaults from ``hoid.reference`` (data/reference/*.toml): Paper II Table III
    limits and step counts, Paper I Table IV initial step counts."""
    from hoid import reference as ref

    lim = {k: tuple(map(float, v)) for k, v in ref.limits("paper2_table3").items() if k != "K_f"}
    return (lim, {k: int(v) for k, v in ref.pool_steps("paper2_table3").items()},
            {k: int(v) for k, v in ref.pool_steps("paper1_table4", density=1).items()})


#: Paper II Table III limits (s, rad/s, -); ζ_nms lower limit 0.05 (App. Table 1.3 prints
#: 0.1; see data/README.md, "Known inconsistencies").  T_lf lower limit 0.1 s.
#: FULL_STEPS: Paper II Table III step counts n_θ (= Paper I d_CP = 12).
#: INITIAL_STEPS: Paper I Table IV n_θ,1 (Eq. 20: n = n_θ,1 · d_CP).
def __getattr__(name: str):
    # read from data/reference on first use, never at import (PEP 562)
    if name in ("DEFAULT_LIMITS", "FULL_STEPS", "INITIAL_STEPS"):
        return dict(zip(("DEFAULT_LIMITS", "FULL_STEPS", "INITIAL_STEPS"), _reference_defaults()))[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

FEEDBACK_NAMES: dict[str, tuple[str, ...]] = {
    "gain": ("K_e", "T_le", "tau_v", "omega_nms", "zeta_nms"),
    "SI": ("K_e", "tau_v", "omega_nms", "zeta_nms"),
    "DI": ("K_e", "T_Le", "tau_v", "omega_nms", "zeta_nms"),
}
UNITS = PARAMETER_UNITS


def grid(lo: float, hi: float, n: int, name: str = "parameter") -> np.ndarray:
    """Paper I Eq. 21: ``n`` equidistant values from ``lo`` to ``hi`` inclusive."""
    if int(n) != n or n < 1:
        raise ParameterError(f"{name}: step count n={n!r} must be a positive integer")
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise ParameterError(f"{name}: limits ({lo!r}, {hi!r}) must be finite with min <= max")
    if n == 1:
        return np.array([float(lo)])
    return lo + (hi - lo) / (n - 1) * np.arange(int(n), dtype=float)


def _check_grid(name: str, values: Any) -> np.ndarray:
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        raise ParameterError(f"pool grid {name!r} is empty")
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"pool grid {name!r} has non-finite values")
    if np.any(np.diff(v) <= 0):
        raise ParameterError(f"pool grid {name!r} must be strictly increasing (unique entries)")
    if name != "tau_f" and np.any(v <= 0):
        raise ParameterError(f"pool grid {name!r} must be > 0, got min {v.min()!r}")
    if name == "tau_f" and np.any(v < 0):
        raise ParameterError(f"pool grid 'tau_f' must be >= 0 (look-ahead), got min {v.min()!r}")
    return v


@dataclass(frozen=True)
class CandidatePool:
    """The closed-loop stability pool Φ (feedback grids and T_lf) and the delay pool Ψ.

    Parameters
    ----------
    plant_kind : {"gain", "SI", "DI"}
        Equalisation of the operator (selects the feedback parameters).
    display : {"preview", "pursuit"}
        Pursuit has no T_lf and no τ_f (H_op = K_f).
    grids : mapping name -> 1-D array
        One strictly increasing vector per parameter: ``FEEDBACK_NAMES[plant_kind]``,
        plus ``T_lf`` and ``tau_f`` for preview.
    """

    plant_kind: str
    display: str
    grids: Mapping[str, np.ndarray] = field(repr=False)

    def __post_init__(self) -> None:
        check_option("plant_kind", self.plant_kind, FEEDBACK_NAMES)
        check_option("display", self.display, ("preview", "pursuit"))
        need = self.names + (("tau_f",) if self.display == "preview" else ())
        missing = [n for n in need if n not in self.grids]
        if missing:
            raise ParameterError(
                f"candidate pool for {self.plant_kind}/{self.display} needs grids for "
                f"{', '.join(need)}; missing {', '.join(missing)}")
        extra = sorted(set(self.grids) - set(need))
        if extra:
            raise ParameterError(f"candidate pool grids {extra} are not parameters of the "
                                 f"{self.plant_kind}/{self.display} pool ({', '.join(need)})")
        object.__setattr__(self, "grids", {n: _check_grid(n, self.grids[n]) for n in need})

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_steps(cls, plant_kind: str, steps: Mapping[str, int] | None = None, *,
                   limits: Mapping[str, tuple[float, float]] | None = None,
                   display: str = "preview") -> "CandidatePool":
        """Pool from limits and step counts (Eq. 21); defaults: the full Paper II pool."""
        lim = dict(_reference_defaults()[0])
        lim.update(limits or {})
        st = dict(_reference_defaults()[1])
        st.update(steps or {})
        names = FEEDBACK_NAMES.get(plant_kind, ()) + (("T_lf", "tau_f") if display == "preview" else ())
        check_option("plant_kind", plant_kind, FEEDBACK_NAMES)
        grids = {}
        for n in names:
            if n not in lim:
                raise ParameterError(f"no limits for {n!r}: pass limits={{'{n}': (min, max)}} "
                                     "(the thesis gives none for the gain plant's lag T_le)")
            if n not in st:
                raise ParameterError(f"no step count for {n!r}: pass steps={{'{n}': n}}")
            grids[n] = grid(lim[n][0], lim[n][1], st[n], n)
        return cls(plant_kind, display, grids)

    @classmethod
    def from_density(cls, plant_kind: str, density: int, *,
                     limits: Mapping[str, tuple[float, float]] | None = None,
                     initial_steps: Mapping[str, int] | None = None,
                     display: str = "preview") -> "CandidatePool":
        """Paper I Eqs. 20–21: ``n_θ = n_θ,1 · d_CP`` steps (d_CP = 12 is the full pool)."""
        if isinstance(density, bool) or int(density) != density \
                or not 1 <= density <= MAX_POOL_DENSITY:
            raise ParameterError(f"pool density d_CP={density!r} is not allowed; allowed: an "
                                 f"integer from 1 to {MAX_POOL_DENSITY}")
        n1 = dict(_reference_defaults()[2])
        n1.update(initial_steps or {})
        steps = {k: int(v) * int(density) for k, v in n1.items()}
        return cls.from_steps(plant_kind, steps, limits=limits, display=display)

    @classmethod
    def from_file(cls, path: str | Path) -> "CandidatePool":
        """Read a pool from JSON: ``{"plant_kind", "display", "grids": {...}}`` or
        ``{"plant_kind", "display", "limits": {...}, "steps": {...}}``."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DataError(f"pool file {str(p)!r}: cannot read JSON ({exc})") from None
        return cls.from_dict(d, source=str(p))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, source: str = "pool") -> "CandidatePool":
        if "plant_kind" not in d:
            raise DataError(f"{source}: key 'plant_kind' is missing")
        kind, disp = d["plant_kind"], d.get("display", "preview")
        if "grids" in d:
            return cls(kind, disp, {k: np.asarray(v, float) for k, v in d["grids"].items()})
        lim = {k: tuple(v) for k, v in d.get("limits", {}).items()}
        if "density" in d:
            return cls.from_density(kind, d["density"], limits=lim, display=disp)
        return cls.from_steps(kind, d.get("steps"), limits=lim, display=disp)

    def to_dict(self) -> dict[str, Any]:
        return {"plant_kind": self.plant_kind, "display": self.display,
                "grids": {k: v.tolist() for k, v in self.grids.items()}}

    def subset(self, **index: Any) -> "CandidatePool":
        """A sub-pool keeping ``grids[name][index]`` (slices or index arrays) per name."""
        g = dict(self.grids)
        for k, ix in index.items():
            if k not in g:
                raise ParameterError(f"subset: {k!r} is not a pool parameter ({', '.join(g)})")
            g[k] = np.atleast_1d(g[k][ix])
        return CandidatePool(self.plant_kind, self.display, g)

    def within(self, window: Mapping[str, tuple[float, float]]) -> "CandidatePool":
        """The sub-pool of the grid values inside ``window`` (name -> (min, max), inclusive).

        The grid points themselves are kept (the step of each grid stays that of its
        Eq. 21 grid over the full limits), so a value of the full grid inside the window
        is a value of the sub-pool.  Paper I Sec. V-B narrows the DI K_e and τ_f limits
        this way above d_CP = 5 to cut the computation time.
        """
        index = {}
        for k, lim in window.items():
            if k not in self.grids:
                raise ParameterError(f"pool window: {k!r} is not a pool parameter ({', '.join(self.grids)})")
            try:
                lo, hi = (float(v) for v in lim)
            except (TypeError, ValueError):
                raise ParameterError(f"pool window {k!r}: {lim!r} must be (min, max)") from None
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
                raise ParameterError(f"pool window {k!r}: ({lo!r}, {hi!r}) must be finite with min <= max")
            g = self.grids[k]
            tol = 1e-9 * max(1.0, abs(hi))  # grid values computed by Eq. 21 carry rounding
            keep = np.flatnonzero((g >= lo - tol) & (g <= hi + tol))
            if keep.size == 0:
                raise ParameterError(f"pool window {k!r} = ({lo:g}, {hi:g}) holds no value of the "
                                     f"grid {g[0]:g}..{g[-1]:g} ({g.size} values)")
            index[k] = keep
        return self.subset(**index)

    # ---------------------------------------------------------------- properties
    @property
    def names(self) -> tuple[str, ...]:
        """Parameters of Φ in canonical order (feedback names, then T_lf for preview)."""
        return FEEDBACK_NAMES[self.plant_kind] + (("T_lf",) if self.display == "preview" else ())

    @property
    def feedback_shape(self) -> tuple[int, ...]:
        return tuple(len(self.grids[n]) for n in FEEDBACK_NAMES[self.plant_kind])

    @property
    def n_feedback(self) -> int:
        return int(np.prod(self.feedback_shape, dtype=np.int64))

    @property
    def n_lf(self) -> int:
        return len(self.grids["T_lf"]) if self.display == "preview" else 1

    @property
    def n_psi(self) -> int:
        return len(self.grids["tau_f"]) if self.display == "preview" else 1

    @property
    def n_entries(self) -> int:
        """Size of Φ before stability filtering (feedback entries × T_lf values)."""
        return self.n_feedback * self.n_lf

    @property
    def psi(self) -> np.ndarray:
        return self.grids["tau_f"] if self.display == "preview" else np.zeros(1)

    def lead_lag(self) -> np.ndarray:
        """The T_Le (DI) or T_le (gain) grid; ``[0.0]`` for SI."""
        return {"DI": lambda: self.grids["T_Le"], "gain": lambda: self.grids["T_le"],
                "SI": lambda: np.zeros(1)}[self.plant_kind]()

    def entry(self, index: int) -> dict[str, float]:
        """Parameter values of the canonical entry ``index`` (0 <= index < n_entries)."""
        if not 0 <= index < self.n_entries:
            raise ParameterError(f"pool entry index {index} outside [0, {self.n_entries})")
        fb, ilf = divmod(int(index), self.n_lf)
        ix = np.unravel_index(fb, self.feedback_shape)
        out = {n: float(self.grids[n][i]) for n, i in zip(FEEDBACK_NAMES[self.plant_kind], ix)}
        if self.display == "preview":
            out["T_lf"] = float(self.grids["T_lf"][ilf])
        return out

    def describe(self) -> dict[str, Any]:
        """Sizes and (min, max, n) per grid, for reports."""
        return {"plant_kind": self.plant_kind, "display": self.display,
                "entries": self.n_entries, "feedback_entries": self.n_feedback,
                "psi_values": self.n_psi,
                "grids": {k: [float(v[0]), float(v[-1]), int(v.size)] for k, v in self.grids.items()}}
