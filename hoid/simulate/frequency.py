"""Exact steady-state Fourier coefficients of the loop at the multisine frequencies
(noiseless), and the forcing helpers the time-domain simulation shares."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from hoid.errors import ParameterError
from hoid.frequency.data import SIGNALS, FrequencyData
from hoid.models.loop import responses
from hoid.models.plants import ControlledElement

__all__ = ["simulate_frequency"]


# ---------------------------------------------------------------------------- helpers
def _forcing_parts(forcing):
    """(harmonics, amplitudes, phases, base period) of a Multisine-like object."""
    return (np.asarray(forcing.harmonics, dtype=np.int64), np.asarray(forcing.amplitudes, float),
            np.asarray(forcing.phases, float), float(forcing.base_period))


def _sines(forcing, t: np.ndarray) -> np.ndarray:
    """Σ A_k sin(ω_k t + φ_k) at times t (s)."""
    k, A, ph, T = _forcing_parts(forcing)
    w = 2 * np.pi * k / T
    out = np.zeros(np.shape(t))
    for wk, ak, pk in zip(w, A, ph):
        out += ak * np.sin(wk * t + pk)
    return out


def _check_pair(forcing_t, forcing_d):
    kt, _, _, T = _forcing_parts(forcing_t)
    if forcing_d is None:
        return kt, np.zeros(0, np.int64), T
    kd, _, _, Td = _forcing_parts(forcing_d)
    if Td != T:
        raise ParameterError(f"target and disturbance base periods differ ({T} s vs {Td} s)")
    if np.intersect1d(kt, kd).size:
        raise ParameterError(f"target and disturbance share harmonics {np.intersect1d(kt, kd).tolist()}")
    return kt, kd, T


# ---------------------------------------------------------------------------- frequency domain
def simulate_frequency(plant: ControlledElement, model, theta, forcing_t, forcing_d=None, *,
                       preview_time: float | None = None,
                       meta: Mapping[str, Any] | None = None) -> FrequencyData:
    """Exact noiseless steady-state frequency data of the loop.

    The window starts at a multiple of the base period, so ``F_t,k = A_k e^{j(φ_k − π/2)}``.

    Parameters
    ----------
    plant : ControlledElement
    model : PreviewModel or VanDerElModel
    theta : parameter vector or mapping
    forcing_t, forcing_d : Multisine (``harmonics``, ``amplitudes``, ``phases``, ``base_period``)
    preview_time : float, optional
        Display preview time τ_p (s) recorded in the data (identification methods choose
        the preview or pursuit model from it); default ``meta["preview_time"]`` or 0.
    """
    kt, kd, T = _check_pair(forcing_t, forcing_d)
    coefs: dict[str, dict[str, np.ndarray]] = {}
    for s, k, forcing in (("t", kt, forcing_t), ("d", kd, forcing_d)):
        if k.size == 0:
            coefs[s] = {sig: np.zeros(0, complex) for sig in SIGNALS}
            continue
        _, A, ph, _ = _forcing_parts(forcing)
        F = A * np.exp(1j * (ph - np.pi / 2))
        r = responses(plant, model, theta, 2 * np.pi * k / T)
        if s == "t":
            X, U = r.H_cl_t * F, r.H_u_t * F
            coefs[s] = {"f_t": F, "f_d": np.zeros_like(F), "x": X, "u": U, "e": F - X}
        else:
            X, U = r.H_cl_d * F, r.H_u_d * F
            coefs[s] = {"f_t": np.zeros_like(F), "f_d": F, "x": X, "u": U, "e": -X}
    coefs["n"] = {sig: np.zeros(0, complex) for sig in SIGNALS}
    k = {"t": kt, "d": kd, "n": np.zeros(0, np.int64)}
    if preview_time is None:
        preview_time = float((meta or {}).get("preview_time", 0.0))
    return FrequencyData(k, coefs, T, plant, float(preview_time),
                         1, {s: {sig: v[None] for sig, v in c.items()} for s, c in coefs.items()},
                         dict(meta or {}))
