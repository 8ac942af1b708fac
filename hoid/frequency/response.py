"""A sampled frequency response ``H(jω)`` on its own frequencies, with its margins.

The describing functions of a condition, a fitted loop evaluated on a grid and an
open loop for the crossover all are one thing: complex values at increasing
frequencies (rad/s).  :class:`FrequencyResponse` keeps the two together, so that no
``(omega, H)`` pair can be mismatched, records how many runs the values come from, and
gives the stability margins of the response taken as an open loop: the gain crossover
and phase margin through the suite's one implementation, :func:`hoid.metrics.crossover`,
and the phase crossover and gain margin (:class:`Margins`, the quantities
python-control's ``margin`` returns).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hoid.errors import DataError

__all__ = ["FrequencyResponse", "Margins"]


@dataclass(frozen=True)
class Margins:
    """Stability margins of an open loop.

    Attributes
    ----------
    omega_c : float
        Gain crossover: first frequency where |H| falls through 1 (0 dB), rad/s; NaN if none.
    phase_margin : float
        ``180° + ∠H(jω_c)``, degrees, in :data:`hoid.metrics.PHASE_MARGIN_BRANCH`; NaN if
        no gain crossover.
    omega_pc : float
        Phase crossover: first frequency where the phase (unwrapped from the first
        point) passes an odd multiple of −180°, rad/s; NaN if none.
    gain_margin : float
        ``1/|H(jω_pc)|`` (absolute, not dB); ``inf`` without a phase crossover.
    found : bool
        Whether a gain crossover was found.
    """

    omega_c: float
    phase_margin: float
    omega_pc: float
    gain_margin: float
    found: bool

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """The four numbers, keys prefixed with ``prefix``."""
        return {f"{prefix}omega_c": self.omega_c, f"{prefix}phase_margin": self.phase_margin,
                f"{prefix}omega_pc": self.omega_pc, f"{prefix}gain_margin": self.gain_margin}


def _phase_crossover(omega: np.ndarray, H: np.ndarray) -> tuple[float, float]:
    """``(omega_pc, gain_margin)`` of sampled values: the phase and ``log|H|``
    interpolated linearly in ``log ω`` between the two points that bracket the crossing."""
    ok = np.isfinite(H) & (H != 0)
    w, H = omega[ok], H[ok]
    if w.size < 2:
        return float("nan"), float("inf")
    ph = np.unwrap(np.angle(H))
    turn = np.floor((ph + np.pi) / (2.0 * np.pi))  # changes where ph passes −180° + m·360°
    idx = np.flatnonzero(np.diff(turn) != 0)
    if not idx.size:
        return float("nan"), float("inf")
    i = int(idx[0])
    target = (max(turn[i], turn[i + 1])) * 2.0 * np.pi - np.pi
    f = (target - ph[i]) / (ph[i + 1] - ph[i])
    lw = np.log(w[i]) + f * (np.log(w[i + 1]) - np.log(w[i]))
    lm = np.log(abs(H[i])) + f * (np.log(abs(H[i + 1])) - np.log(abs(H[i])))
    return float(np.exp(lw)), float(np.exp(-lm))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Complex response values at increasing frequencies.

    Parameters
    ----------
    omega : array (n,)
        Frequencies, rad/s, > 0 and strictly increasing.
    H : complex array (..., n)
        Response values; the last axis is frequency (leading axes e.g. runs).
    name : str
        What the response is, e.g. ``"H_ol_t"`` or ``"H_ox (fitted)"``.
    n_runs : int
        How many runs the values come from (1 for a model or a single run).
    """

    omega: np.ndarray
    H: np.ndarray
    name: str = ""
    n_runs: int = 1

    def __post_init__(self) -> None:
        w = np.asarray(self.omega, dtype=float).reshape(-1)
        H = np.asarray(self.H, dtype=complex)
        if H.shape[-1:] != w.shape:
            raise DataError(f"frequency response {self.name or ''}: {H.shape[-1] if H.ndim else 0} "
                            f"values per row for {w.size} frequencies")
        if w.size and (w[0] <= 0 or np.any(np.diff(w) <= 0)):
            raise DataError(f"frequency response {self.name or ''}: omega must be > 0 and strictly "
                            "increasing (rad/s)")
        if int(self.n_runs) < 1:
            raise DataError(f"frequency response {self.name or ''}: n_runs={self.n_runs!r} must be >= 1")
        object.__setattr__(self, "n_runs", int(self.n_runs))
        object.__setattr__(self, "omega", _frozen(w))
        object.__setattr__(self, "H", _frozen(H))

    @classmethod
    def from_function(cls, fn: Callable[[np.ndarray], np.ndarray], omega, name: str = "") -> "FrequencyResponse":
        """Evaluate ``fn(omega)`` (complex) on ``omega`` (rad/s)."""
        w = np.asarray(omega, dtype=float)
        return cls(w, np.asarray(fn(w), dtype=complex), name)

    def __len__(self) -> int:
        return int(self.omega.size)

    @property
    def magnitude(self) -> np.ndarray:
        """``|H|``."""
        return np.abs(self.H)

    @property
    def magnitude_db(self) -> np.ndarray:
        """``20 log10 |H|``, dB."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase along frequency, unwrapped from the first point, degrees."""
        return np.degrees(np.unwrap(np.angle(self.H), axis=-1))

    def margins(self) -> Margins:
        """Gain crossover and phase margin, phase crossover and gain margin of this
        response taken as an open loop (:class:`Margins`); needs one row."""
        from hoid.metrics import crossover

        if self.H.ndim != 1:
            raise DataError(f"margins of {self.name or 'a response'} need one row; got shape {self.H.shape}")
        c = crossover(self.omega, self.H)
        w_pc, gm = _phase_crossover(self.omega, self.H)
        return Margins(c.omega_c, c.phase_margin, w_pc, gm, c.found)

    def series(self, other: "FrequencyResponse | complex | np.ndarray", name: str = "") -> "FrequencyResponse":
        """Series connection ``self · other`` on the same frequencies (e.g. ``H_ox · H_ce``)."""
        if isinstance(other, FrequencyResponse):
            if other.omega.shape != self.omega.shape or not np.allclose(other.omega, self.omega, rtol=1e-12):
                raise DataError(f"series connection of {self.name or 'a response'} and "
                                f"{other.name or 'a response'} needs the same frequencies")
            other = other.H
        return FrequencyResponse(self.omega, self.H * np.asarray(other, dtype=complex), name or self.name,
                                 self.n_runs)

    def select(self, mask) -> "FrequencyResponse":
        """The response at the frequencies where ``mask`` (bool, (n,)) is true."""
        m = np.asarray(mask, dtype=bool)
        return FrequencyResponse(self.omega[m], self.H[..., m], self.name, self.n_runs)

    def to_frame(self):
        """One row per frequency (single-row responses): omega, real, imag, mag_db, phase_deg."""
        import pandas as pd

        if self.H.ndim != 1:
            raise DataError("to_frame needs a single-row response")
        return pd.DataFrame({"omega": self.omega, "real": self.H.real, "imag": self.H.imag,
                             "mag_db": self.magnitude_db, "phase_deg": self.phase_deg})
