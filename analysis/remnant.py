"""Power spectra, variance decomposition and the remnant (noise) ratio (App. 7.1,
Prelim. Sec. 7.1.3), from frequency data with per-run coefficients.

Definitions
-----------
* Variance carried by harmonic k of one run: ``P_k = |X_k|²/2`` (coefficient convention
  of :mod:`hoid.frequency.spectral`: a sine of amplitude A has ``|X_k| = A``, variance ``A²/2``).
  The one-sided PSD in signal²/(rad/s) is ``P_k/Δω`` with ``Δω = 2π/T``.
* Variance of a run: ``σ² = Σ P_k`` over the target, disturbance and remnant harmonics
  held (DC excluded; up to Nyquist unless the data were limited by ``omega_max``).
* Remnant at a forcing frequency: :func:`hoid.frequency.spectral.remnant_at`, interpolated
  linearly in k between the nearest remnant harmonics below and above (van der El et
  al. 2019, as in App. 7.1), capped at the measured ``P_k`` so that no part is negative.
* Decomposition: target ``Σ_{k_t}(P_k − P̂_n,k)``, disturbance ``Σ_{k_d}(P_k − P̂_n,k)``,
  remnant ``Σ_{k_n} P_k + Σ_{k_t∪k_d} P̂_n,k``; the three add up to ``σ²`` exactly.
* SNR weights ρ of Paper II Eq. 10: :func:`hoid.frequency.spread.snr_weights` (same interpolation).
* Noise ratio ``σ²_u,n/σ²_u``: per run, then averaged over the runs.  Never from the
  complex run average (averaging incoherent remnant divides its power by N_runs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoid.errors import DataError
from hoid.frequency.data import FrequencyData
from hoid.frequency.spectral import bin_power, remnant_at

__all__ = ["VarianceParts", "run_power", "variance_decomposition",
           "noise_ratio", "psd"]


def _per_run(fd: FrequencyData, signal: str, which: str) -> np.ndarray:
    if fd.per_run is not None:
        return fd.per_run[which][signal]
    return fd.coefs[which][signal][None, :]


def run_power(fd: FrequencyData, signal: str, which: str) -> np.ndarray:
    """Per-run variance per harmonic ``|X_k|²/2`` at set ``which``; (n_runs, n_set)."""
    return bin_power(_per_run(fd, signal, which))


@dataclass(frozen=True)
class VarianceParts:
    """Variance of one signal split into target, disturbance and remnant parts.

    Each field holds one value per run (signal units², inch²).
    """

    signal: str
    total: np.ndarray
    target: np.ndarray
    disturbance: np.ndarray
    remnant: np.ndarray

    def mean(self) -> dict[str, float]:
        """Run-averaged parts."""
        return {f: float(np.mean(getattr(self, f))) for f in ("total", "target", "disturbance", "remnant")}

    @property
    def remnant_ratio(self) -> np.ndarray:
        """Per-run ``σ²_n/σ²``."""
        return self.remnant / self.total


def variance_decomposition(fd: FrequencyData, signal: str = "u") -> VarianceParts:
    """Split the per-run variance of ``signal`` ("u", "e" or "x") into its parts."""
    k_n = fd.k["n"]
    p_n = run_power(fd, signal, "n")
    remnant = p_n.sum(axis=1)
    parts = {}
    for name, which in (("target", "t"), ("disturbance", "d")):
        kf = fd.k[which]
        if kf.size == 0:
            parts[name] = np.zeros(p_n.shape[0])
            continue
        pf = run_power(fd, signal, which)
        pn = remnant_at(k_n, p_n, kf, pf)  # capped: no negative forced part
        parts[name] = (pf - pn).sum(axis=1)
        remnant = remnant + pn.sum(axis=1)
    total = parts["target"] + parts["disturbance"] + remnant
    return VarianceParts(signal, total, parts["target"], parts["disturbance"], remnant)


def noise_ratio(fd: FrequencyData) -> np.ndarray:
    """Per-run remnant ratio ``σ²_u,n/σ²_u`` of the control output u."""
    return variance_decomposition(fd, "u").remnant_ratio


def psd(fd: FrequencyData, signal: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Run-averaged one-sided PSD of ``signal``, signal²/(rad/s), per frequency set.

    Returns ``{"t": (omega, S), "d": (...), "n": (...)}`` (power averaged over runs).
    """
    dw = 2 * np.pi / fd.base_period
    return {s: (fd.omega(s), run_power(fd, signal, s).mean(axis=0) / dw) for s in ("t", "d", "n")}
