"""The weighted spread of describing functions over runs (Paper II Eqs. 10–11).

:func:`df_spread` is the formula on per-run DF estimates; :func:`snr_weights` the
weights ρ of Eq. 10 from the control output's coefficients.  Which DFs, at which
frequencies, is decided once, in :mod:`hoid.frequency.describing`.
"""

from __future__ import annotations

import numpy as np

from hoid.errors import DataError
from hoid.frequency.spectral import bin_power, remnant_at

__all__ = ["df_spread", "snr_weights"]


def df_spread(H_runs, rho=None) -> tuple[np.ndarray, float]:
    """Weighted spread of DF estimates over runs (Paper II Eqs. 10–11).

    ``σ_k = sqrt(Σ_i ρ_i,k |Ĥ_i,k − μ̂_k|² / N_runs)`` with ``μ̂_k`` the mean over runs,
    and the frequency average ``μ_σ = (1/N_DF) Σ_k σ_k``.

    Parameters
    ----------
    H_runs : array complex (N_runs, N_DF)
        One DF estimate per run.
    rho : array (N_runs, N_DF) or (N_runs,), optional
        Weights ρ (the thesis uses the signal-to-noise ratio of each point); default 1.

    Returns
    -------
    sigma : ndarray (N_DF,)
    mean_sigma : float
    """
    H = np.asarray(H_runs, dtype=complex)
    if H.ndim != 2 or H.shape[0] < 2:
        raise DataError(f"df_spread needs H_runs of shape (N_runs >= 2, N_DF), got {H.shape}")
    if not np.all(np.isfinite(H)):
        raise DataError("df_spread: H_runs contains NaN or infinite values")
    w = np.ones(H.shape) if rho is None else np.broadcast_to(
        np.asarray(rho, dtype=float).reshape(H.shape[0], -1), H.shape)
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise DataError("df_spread: weights rho must be finite and >= 0")
    mu = H.mean(axis=0)
    sigma = np.sqrt(np.sum(w * np.abs(H - mu) ** 2, axis=0) / H.shape[0])
    return sigma, float(np.mean(sigma))


def snr_weights(u_forced, k_forced, u_remnant, k_remnant) -> np.ndarray:
    """Weights ``ρ_i,k = 1 − Ŝ_uu,n/S_uu`` of Paper II Eq. 10, per run and frequency.

    Parameters
    ----------
    u_forced : complex array (..., n)
        Coefficients of the control output u at the forcing harmonics ``k_forced`` (one
        row per run).
    k_forced : int array (n,)
    u_remnant : complex array (..., m)
        Coefficients of u at the remnant harmonics ``k_remnant`` (same leading shape).
    k_remnant : int array (m,), increasing

    Returns
    -------
    ndarray (..., n)
        The remnant power at each forcing harmonic is that of
        :func:`hoid.frequency.spectral.remnant_at` (capped at the measured power, as in the
        variance decomposition), ρ is clipped to [0, 1] and 0 where u carries no power;
        all ones without remnant harmonics.
    """
    p = bin_power(np.asarray(u_forced))
    k_n = np.asarray(k_remnant)
    if k_n.size == 0:
        return np.ones(p.shape)
    if k_n.size == 1:  # one remnant harmonic: its power is the estimate everywhere
        p_rem = np.broadcast_to(bin_power(np.asarray(u_remnant)), p.shape)
    else:
        p_rem = remnant_at(k_n, bin_power(np.asarray(u_remnant)), k_forced, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(p > 0, 1.0 - p_rem / p, 0.0)
    return np.clip(r, 0.0, 1.0)
