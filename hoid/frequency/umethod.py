"""The U-method terms and the VAF of the modelled control output (Paper II Eqs. 8, 15).

``U_mod = H_ot F_t − H_ox X`` uses the measured coefficients of f_t and x at every
frequency (f_t is ~0 off ω_t, so at ω_d and ω_n only the feedback path is fitted).
:func:`u_terms` gives the measured terms at chosen frequency sets (the U methods' cost
rows and the VAF use the same ones); :func:`vaf_of` is the suite's one VAF of a fitted
operator model on frequency data, for every method family, the studies and the
analysis.
"""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from hoid.errors import check_option
from hoid.metrics import vaf

__all__ = ["u_terms", "vaf_of"]


def _coef(data, sig: str, s: str) -> np.ndarray:
    return np.asarray(data.coef(sig, s), dtype=complex)


def u_terms(data, sets: Sequence[str], omega_max: float | None) -> dict[str, np.ndarray]:
    """The terms of ``U = H_ot F_t − H_ox X`` (Paper II Eq. 8) at the sets ``sets``.

    Returns ``omega`` (rad/s), ``y`` = U, ``a`` = F_t, ``b`` = −X and ``h`` (harmonic
    numbers), each concatenated over ``sets`` in the order given; remnant rows ("n") only
    up to ``omega_max`` (rad/s; None: all).
    """
    parts = {k: [] for k in ("omega", "y", "a", "b", "h")}
    ft_scale = float(np.max(np.abs(_coef(data, "f_t", "t")), initial=0.0))
    for s in sets:
        w = np.asarray(data.omega(s), dtype=float)
        keep = np.ones(w.size, bool) if (s != "n" or omega_max is None) else (w <= omega_max)
        parts["omega"].append(w[keep])
        parts["y"].append(_coef(data, "u", s)[keep])
        ft = _coef(data, "f_t", s)[keep]
        if s != "t":
            # f_t has no power off ω_t by design; what the DFT leaves there is rounding
            # residue (~1e-16 of the target amplitudes): exact zeros let the kernel skip
            # the prefilter at those rows.  Larger values (a leaking target) are kept.
            ft = np.where(np.abs(ft) <= 1e-12 * ft_scale, 0.0, ft)
        parts["a"].append(ft)
        parts["b"].append(-_coef(data, "x", s)[keep])
        parts["h"].append(np.asarray(data.k[s])[keep])
    out = {k: np.concatenate(v) for k, v in parts.items()}
    return out


def vaf_of(data, model, theta, *, frequencies: Literal["forcing", "all"] = "all",
           omega_max: float | None = None) -> float:
    """VAF of ``U_mod = H_ot F_t − H_ox X`` against U (Paper II Eq. 15), percent.

    ``frequencies="all"`` uses ω_t, ω_d and the remnant frequencies up to ``omega_max``
    (default: the highest forcing frequency); ``"forcing"`` only ω_t and ω_d.  Variances
    are sums of squared coefficient magnitudes (Parseval).
    """
    sets = ["t"] + (["d"] if data.has_disturbance else [])
    if omega_max is None:
        omega_max = float(max(np.max(data.omega(s)) for s in sets))
    if check_option("vaf frequencies", frequencies, ("forcing", "all")) == "all":
        sets = sets + ["n"]
    r = u_terms(data, sets, omega_max)
    theta = np.asarray(theta, dtype=float)
    Umod = model.H_oe(r["omega"], theta) * (model.H_op(r["omega"], theta) * r["a"] + r["b"])
    if not np.any(r["y"]) or not np.all(np.isfinite(Umod)):
        return float("nan")  # no measured power, or a model without a finite response
    return vaf(r["y"], Umod)  # the suite's one VAF (hoid.metrics)
