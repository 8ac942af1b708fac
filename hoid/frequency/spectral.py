"""The one DFT of the suite and the remnant-power estimate built on it.

Convention (complex amplitude): for ``N`` samples covering exactly one base period ``T``
(``N = T·fs``), the Fourier coefficient at harmonic ``n`` is

    X_n = (2/N) Σ_i x[i] exp(−j 2π n i / N)

so a sinusoid ``A sin(ω_n t + φ)`` (``ω_n = 2πn/T``, ``t`` from the window start) gives
``X_n = A exp(j(φ − π/2))``, and the signal's variance is ``Σ_n |X_n|²/2`` over
``0 < n < N/2`` (plus the Nyquist bin with weight 1/4 when N is even).

Run variances are taken over the harmonics ``1 .. highest_harmonic(N)``: DC and the
Nyquist bin (which no forcing sine uses and whose coefficient is real, so it has no
phase) are left out, by :class:`~hoid.frequency.data.FrequencyData` and
:func:`remnant_power` alike, so a variance means the same in the simulator and in the
analysis.
"""

from __future__ import annotations

import numpy as np

from hoid.errors import DataError

__all__ = [
    "fourier_coefficients",
    "all_coefficients",
    "bin_power",
    "highest_harmonic",
    "remnant_at",
    "remnant_power",
]


def fourier_coefficients(x, fs: float, harmonics, *, axis: int = -1) -> np.ndarray:
    """Fourier coefficients of ``x`` at integer ``harmonics`` of its window length.

    Parameters
    ----------
    x : array_like
        Samples covering exactly one base period along ``axis``.
    fs : float
        Sample rate (Hz); only used to check that harmonics are below Nyquist.
    harmonics : array_like of int
        Harmonic indices ``n_k`` (ω_k = 2π n_k/T).
    axis : int
        Time axis.

    Returns
    -------
    ndarray of complex
        ``X_k`` with the time axis replaced by the harmonic axis (moved last).
    """
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise DataError("signal contains NaN or infinite samples")
    x = np.moveaxis(x, axis, -1)
    n_samp = x.shape[-1]
    k = np.asarray(harmonics, dtype=int)
    if k.size and (k.min() < 0 or k.max() > n_samp // 2):
        raise DataError(f"harmonics must lie in 0..{n_samp // 2} for {n_samp} samples "
                        f"(fs={fs} Hz); got {k.min()}..{k.max()}")
    spec = np.fft.rfft(x, axis=-1)
    return spec[..., k] * (2.0 / n_samp)


def all_coefficients(x, *, axis: int = -1) -> np.ndarray:
    """Coefficients at every harmonic ``0 .. N//2`` (same scaling)."""
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    return np.fft.rfft(x, axis=-1) * (2.0 / x.shape[-1])


def highest_harmonic(n_samples: int) -> int:
    """Highest harmonic of a run's variance for ``n_samples`` samples: below Nyquist."""
    return (int(n_samples) - 1) // 2


def bin_power(coefs: np.ndarray) -> np.ndarray:
    """Variance carried by each harmonic, ``|X_k|²/2``."""
    return 0.5 * np.abs(coefs) ** 2


def remnant_at(k_remnant, p_remnant, k_forced, p_forced=None) -> np.ndarray:
    """Remnant variance at forcing harmonics, from the remnant harmonics around them.

    The suite's one estimate of the remnant under a forcing sine (Prelim. Sec. 7.1.3;
    van der El et al. 2019): linear in the harmonic number between the nearest remnant
    harmonics below and above, the nearest value outside their range.

    Parameters
    ----------
    k_remnant : int array (m,), increasing
        Remnant harmonics (at least 2).
    p_remnant : array (..., m)
        Variance per remnant harmonic, ``|X_k|²/2``, one row per run.
    k_forced : int array (n,)
        Forcing harmonics to estimate the remnant at.
    p_forced : array (..., n), optional
        Measured variance at ``k_forced``.  When given, the estimate is capped at it,
        so that the forced part ``p_forced − remnant`` is never negative; without it
        the estimate stays linear in the remnant power (as the simulator's remnant-gain
        solution needs).

    Returns
    -------
    ndarray (..., n)
    """
    k_n = np.asarray(k_remnant, int)
    if k_n.size < 2:
        raise DataError(f"need ≥ 2 remnant harmonics to interpolate the remnant; got {k_n.size}")
    p = np.asarray(p_remnant, float)
    flat = p.reshape(-1, p.shape[-1])
    kf = np.asarray(k_forced, float)
    est = np.stack([np.interp(kf, k_n.astype(float), row) for row in flat]).reshape(p.shape[:-1] + kf.shape)
    if p_forced is not None:
        est = np.minimum(est, np.asarray(p_forced, float))
    return est


def remnant_power(u_all: np.ndarray, forcing_k, *, cap: bool = True,
                  n_samples: int | None = None) -> tuple[float, float]:
    """Remnant variance and total variance of a signal from its coefficients.

    Parameters
    ----------
    u_all : complex array, shape (N//2 + 1,)
        Coefficients at every harmonic 0..N//2 (:func:`all_coefficients`).
    forcing_k : array of int
        Harmonics at which the forcing functions have power.
    cap : bool
        Cap the remnant at each forcing bin at the bin's power (:func:`remnant_at`);
        False keeps the estimate linear in the remnant power.
    n_samples : int, optional
        N; default ``2·(len(u_all) − 1)`` (an even window, as every run of the suite).

    Returns
    -------
    (sigma2_remnant, sigma2_total)
        Over the harmonics ``1 .. highest_harmonic(N)`` (module docstring).  Remnant
        variance: the power at all non-forcing bins plus, at the forcing bins, the power
        interpolated from the neighbouring remnant bins; total variance: the power at
        all those bins.
    """
    n = 2 * (len(u_all) - 1) if n_samples is None else int(n_samples)
    p = bin_power(u_all)[: highest_harmonic(n) + 1]
    k = np.arange(len(p))
    forcing = np.zeros(len(p), bool)
    fk = np.asarray(forcing_k, dtype=int)
    forcing[fk[(fk > 0) & (fk < len(p))]] = True
    rem = (~forcing) & (k > 0)
    total = float(p[1:].sum())
    if rem.sum() < 2:
        return float(p[rem].sum()), total
    under = remnant_at(k[rem], p[rem], k[forcing], p[forcing] if cap else None)
    return float(p[rem].sum() + under.sum()), total
