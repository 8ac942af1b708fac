"""A sampled frequency response ``H(jω)`` on its own frequencies, with its margins.

The describing functions of a condition, a fitted loop evaluated on a grid and an
open loop for the crossover all are one thing: complex values at increasing
frequencies (rad/s).  :class:`FrequencyResponse` keeps the two together, so that no
``(omega, H)`` pair can be mismatched, and gives the crossover frequency and phase
margin through the suite's one implementation, :func:`hoid.metrics.crossover`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hoid.errors import DataError

__all__ = ["FrequencyResponse"]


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
    """

    omega: np.ndarray
    H: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        w = np.asarray(self.omega, dtype=float).reshape(-1)
        H = np.asarray(self.H, dtype=complex)
        if H.shape[-1:] != w.shape:
            raise DataError(f"frequency response {self.name or ''}: {H.shape[-1] if H.ndim else 0} "
                            f"values per row for {w.size} frequencies")
        if w.size and (w[0] <= 0 or np.any(np.diff(w) <= 0)):
            raise DataError(f"frequency response {self.name or ''}: omega must be > 0 and strictly "
                            "increasing (rad/s)")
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

    def margins(self):
        """Crossover frequency and phase margin (:class:`hoid.metrics.Crossover`) of this
        response taken as an open loop; needs one row."""
        from hoid.metrics import crossover

        if self.H.ndim != 1:
            raise DataError(f"margins of {self.name or 'a response'} need one row; got shape {self.H.shape}")
        return crossover(self.omega, self.H)

    def series(self, other: "FrequencyResponse | complex | np.ndarray", name: str = "") -> "FrequencyResponse":
        """Series connection ``self · other`` on the same frequencies (e.g. ``H_ox · H_ce``)."""
        if isinstance(other, FrequencyResponse):
            if other.omega.shape != self.omega.shape or not np.allclose(other.omega, self.omega, rtol=1e-12):
                raise DataError(f"series connection of {self.name or 'a response'} and "
                                f"{other.name or 'a response'} needs the same frequencies")
            other = other.H
        return FrequencyResponse(self.omega, self.H * np.asarray(other, dtype=complex), name or self.name)

    def select(self, mask) -> "FrequencyResponse":
        """The response at the frequencies where ``mask`` (bool, (n,)) is true."""
        m = np.asarray(mask, dtype=bool)
        return FrequencyResponse(self.omega[m], self.H[..., m], self.name)

    def to_frame(self):
        """One row per frequency (single-row responses): omega, real, imag, mag_db, phase_deg."""
        import pandas as pd

        if self.H.ndim != 1:
            raise DataError("to_frame needs a single-row response")
        return pd.DataFrame({"omega": self.omega, "real": self.H.real, "imag": self.H.imag,
                             "mag_db": self.magnitude_db, "phase_deg": self.phase_deg})
