"""The multisine signal type and its crest factor.

Its Fourier coefficients come from the one DFT of the suite,
:func:`hoid.frequency.spectral.fourier_coefficients`.

A forcing function is a sum of sines at integer harmonics of a base period ``T``
(Paper II Eq. 9, Prelim. Eq. 7.1)::

    f(t) = Σ_k A_k sin(ω_k t + φ_k),    ω_k = 2π n_k / T

Signals in display units (inch), times in s, frequencies in rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.fft import irfft, next_fast_len

from hoid.errors import DataError, ParameterError

__all__ = ["Multisine", "crest_factors"]


# ---------------------------------------------------------------------------- signal type
def _frozen_array(x: Any, dtype: Any, name: str) -> np.ndarray:
    try:
        arr = np.array(x, dtype=dtype).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"multisine {name}={x!r} must be a 1-D array of numbers") from None
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Multisine:
    """A sum of sines at integer harmonics of a base period.

    Parameters
    ----------
    harmonics : array of int
        Harmonic numbers ``n_k >= 1`` (distinct); ``ω_k = 2π n_k / base_period``.
    amplitudes : array of float
        Amplitudes ``A_k >= 0`` in inch.
    phases : array of float
        Phases ``φ_k`` in rad.
    base_period : float
        Base (measurement) period ``T`` in s.
    """

    harmonics: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    base_period: float

    def __post_init__(self) -> None:
        raw = np.asarray(self.harmonics)
        if raw.dtype.kind == "f" and not np.all(raw == np.round(raw)):
            raise ParameterError(f"multisine harmonics={raw.tolist()} must be integers (n_k of ω_k = 2π n_k/T)")
        h = _frozen_array(np.round(raw) if raw.dtype.kind == "f" else raw, np.int64, "harmonics")
        a = _frozen_array(self.amplitudes, float, "amplitudes")
        p = _frozen_array(self.phases, float, "phases")
        if h.size == 0:
            raise ParameterError("multisine needs at least one harmonic")
        if not (h.size == a.size == p.size):
            raise ParameterError(
                f"multisine harmonics, amplitudes and phases must have equal lengths, got "
                f"{h.size}, {a.size} and {p.size}")
        if np.any(h < 1):
            raise ParameterError(f"multisine harmonics={h.tolist()} must all be >= 1")
        if np.unique(h).size != h.size:
            raise ParameterError(f"multisine harmonics={h.tolist()} contain duplicates; they must be distinct")
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ParameterError(f"multisine amplitudes={a.tolist()} must be finite and >= 0 (inch)")
        if not np.all(np.isfinite(p)):
            raise ParameterError(f"multisine phases={p.tolist()} must be finite (rad)")
        T = float(self.base_period)
        if not (math.isfinite(T) and T > 0):
            raise ParameterError(f"multisine base_period={self.base_period!r} s must be finite and > 0")
        object.__setattr__(self, "harmonics", h)
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "phases", p)
        object.__setattr__(self, "base_period", T)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Multisine):
            return NotImplemented
        return (self.base_period == other.base_period
                and np.array_equal(self.harmonics, other.harmonics)
                and np.array_equal(self.amplitudes, other.amplitudes)
                and np.array_equal(self.phases, other.phases))

    def __hash__(self) -> int:
        return hash((self.base_period, self.harmonics.tobytes(), self.amplitudes.tobytes(),
                     self.phases.tobytes()))

    def __repr__(self) -> str:
        return (f"Multisine(n_sines={self.n_sines}, base_period={self.base_period:g} s, "
                f"omega={self.omega.min():.3g}..{self.omega.max():.3g} rad/s, std={self.std:.4g} inch)")

    # ------------------------------------------------------------------ properties
    @property
    def n_sines(self) -> int:
        """Number of sines ``N_f``."""
        return int(self.harmonics.size)

    @property
    def omega_base(self) -> float:
        """Base frequency ``ω_b = 2π/T`` in rad/s."""
        return 2.0 * np.pi / self.base_period

    @property
    def omega(self) -> np.ndarray:
        """Frequencies ``ω_k = 2π n_k / T`` in rad/s."""
        return self.omega_base * self.harmonics

    @property
    def variance(self) -> float:
        """Variance over a base period, ``Σ A_k² / 2`` (inch²)."""
        return float(np.sum(self.amplitudes ** 2) / 2.0)

    @property
    def std(self) -> float:
        """Standard deviation over a base period (inch)."""
        return math.sqrt(self.variance)

    # ------------------------------------------------------------------ evaluation
    def signal(self, t: np.ndarray | float, *, derivative: int = 0) -> np.ndarray:
        """Evaluate ``Σ A_k sin(ω_k t + φ_k)`` (or its ``derivative``-th time derivative).

        Parameters
        ----------
        t : array_like
            Times in s, any shape; e.g. ``t + tau`` to read the target ahead.
        derivative : int, optional
            0 for the signal (inch), 1 for its rate (inch/s), 2 for inch/s², ...

        Returns
        -------
        ndarray
            Same shape as ``t``.
        """
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or derivative < 0:
            raise ParameterError(f"derivative={derivative!r} must be an integer >= 0")
        t = np.asarray(t, dtype=float)
        w = self.omega
        amp = self.amplitudes * w ** derivative
        shift = self.phases + derivative * np.pi / 2.0
        flat = t.reshape(-1)
        out = np.empty(flat.size)
        chunk = max(1, 2 ** 21 // w.size)  # bound the (chunk, N_f) temporary to ~16 MB
        for s in range(0, flat.size, chunk):
            out[s:s + chunk] = np.sin(np.multiply.outer(flat[s:s + chunk], w) + shift) @ amp
        return out.reshape(t.shape)

    __call__ = signal

    def sample(self, fs: float, duration: float, t0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Sample at ``fs`` Hz for ``duration`` s starting at ``t0`` s.

        Returns
        -------
        t, x : ndarray
            ``N = round(duration·fs)`` times ``t0 + i/fs`` and the signal values.
        """
        n = _n_samples(fs, duration)
        t = t0 + np.arange(n) / float(fs)
        return t, self.signal(t)

    def crest_factor(self, fs: float | None = None) -> float:
        """Crest factor ``max|f| / σ_f`` over one base period.

        Parameters
        ----------
        fs : float, optional
            Sample rate (Hz) at which the peak is taken, e.g. the experiment's 100 Hz.
            By default the peak comes from an FFT with at least 32 samples per period of
            the highest sine (the value the design routine uses).
        """
        if fs is None:
            return float(crest_factors(self.harmonics, self.amplitudes, self.phases[None, :])[0])
        _, x = self.sample(fs, self.base_period)
        return float(np.max(np.abs(x)) / self.std)

    # ------------------------------------------------------------------ variants, I/O
    def with_phases(self, phases: Sequence[float]) -> "Multisine":
        """Same harmonics and amplitudes with other phases (rad)."""
        return Multisine(self.harmonics, self.amplitudes, phases, self.base_period)

    def scaled_to_std(self, std: float) -> "Multisine":
        """Amplitudes scaled so that the standard deviation is ``std`` inch."""
        if not (math.isfinite(std) and std > 0):
            raise ParameterError(f"std={std!r} inch must be finite and > 0")
        return Multisine(self.harmonics, self.amplitudes * (std / self.std), self.phases, self.base_period)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (run-file metadata)."""
        return {"harmonics": self.harmonics.tolist(), "amplitudes": self.amplitudes.tolist(),
                "phases": self.phases.tolist(), "base_period": self.base_period}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Multisine":
        """Inverse of :meth:`to_dict`."""
        missing = [k for k in ("harmonics", "amplitudes", "phases", "base_period") if k not in d]
        if missing:
            raise DataError(f"multisine description lacks key(s) {missing}; it has {sorted(d)}")
        return cls(d["harmonics"], d["amplitudes"], d["phases"], d["base_period"])


def _n_samples(fs: float, duration: float) -> int:
    if not (math.isfinite(fs) and fs > 0):
        raise ParameterError(f"sample rate fs={fs!r} Hz must be finite and > 0")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration={duration!r} s must be finite and > 0")
    n = round(duration * fs)
    if abs(n - duration * fs) > 1e-6 * max(1.0, n):
        raise ParameterError(
            f"duration={duration!r} s at fs={fs!r} Hz is {duration * fs!r} samples; it must be a whole number")
    return int(n)


# ---------------------------------------------------------------------------- crest factor
_OVERSAMPLE = 32


def crest_factors(harmonics: Sequence[int], amplitudes: Sequence[float], phases: np.ndarray,
                  *, oversample: int = _OVERSAMPLE) -> np.ndarray:
    """Crest factors ``max|f|/σ_f`` of many phase sets, over one base period.

    Parameters
    ----------
    harmonics, amplitudes : (K,)
    phases : (..., K) array of rad
    oversample : int
        Samples per period of the highest harmonic (at least); the peak is then low by
        at most ``1 − cos(π/oversample)``.

    Returns
    -------
    ndarray, shape ``phases.shape[:-1]``
    """
    x, sigma = _period_signals(np.asarray(harmonics), np.asarray(amplitudes, float), np.asarray(phases, float),
                               oversample)
    return np.max(np.abs(x), axis=-1) / sigma


def _grid_len(n_max: int, oversample: int) -> int:
    return next_fast_len(max(64, oversample * int(n_max)), real=True)


def _period_signals(h: np.ndarray, a: np.ndarray, ph: np.ndarray, oversample: int):
    """One base period of each phase set on an N-point grid via an inverse real FFT."""
    n = _grid_len(int(h.max()), oversample)
    spec = np.zeros(ph.shape[:-1] + (n // 2 + 1,), dtype=complex)
    # A sin(θ + φ) = Re(−j A e^{jφ} e^{jθ}); irfft halves non-DC bins' weight → factor n/2
    spec[..., h] = (-0.5j * n) * a * np.exp(1j * ph)
    return irfft(spec, n=n, axis=-1), math.sqrt(float(np.sum(a ** 2)) / 2.0)
