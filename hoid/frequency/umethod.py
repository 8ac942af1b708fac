"""The U-method terms and the VAF of the modelled control output (Paper II Eqs. 8, 15).

``U_mod = H_ot F_t − H_ox X`` uses the measured coefficients of f_t and x at every
frequency (f_t is ~0 off ω_t, so at ω_d and ω_n only the feedback path is fitted).
:func:`u_terms` gives the measured terms at chosen frequency sets (the U methods' cost
rows and the VAF use the same ones); :func:`vaf_of` is the suite's one VAF of a fitted
operator model on frequency data, for every method family, the studies and the
analysis.

With ``scatter=True``, :func:`u_terms` also gives the run-to-run scatter of U and X at
each row, the noise model of the U methods' sample-maximum-likelihood weighting
(:mod:`hoid.identify.rows`, ``weights="sml"``).
"""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from hoid.errors import check_option
from hoid.metrics import vaf

__all__ = ["u_terms", "vaf_of", "MIN_SCATTER_RUNS"]

#: Fewest runs whose scatter gives the noise model of ``scatter=True``: the sample
#: variance of complex data from M runs has 2(M − 1) real degrees of freedom, and the
#: expected inverse variance (the sample-ML weight) is finite only above 2 of them.
MIN_SCATTER_RUNS = 3


def _coef(data, sig: str, s: str) -> np.ndarray:
    return np.asarray(data.coef(sig, s), dtype=complex)


def u_terms(data, sets: Sequence[str], omega_max: float | None, *,
            scatter: bool = False) -> dict[str, np.ndarray]:
    """The terms of ``U = H_ot F_t − H_ox X`` (Paper II Eq. 8) at the sets ``sets``.

    Returns ``omega`` (rad/s), ``y`` = U, ``a`` = F_t, ``b`` = −X and ``h`` (harmonic
    numbers), each concatenated over ``sets`` in the order given; remnant rows ("n") only
    up to ``omega_max`` (rad/s; None: all).

    ``scatter=True`` adds the variance of the run average of U and X from the scatter of
    the ``M = data.n_runs`` phase-corrected runs (``δ`` = a run minus the average):
    ``s_uu = Σ|δU|²/(M(M−1))``, ``s_xx = Σ|δX|²/(M(M−1))`` and the complex covariance
    ``c_xu = Σ δX·conj(δU)/(M(M−1))``.  The residual of a model ``H_oe`` at a row,
    ``U − H_oe(H_op F_t − X)``, then has the variance ``s_uu + |H_oe|² s_xx +
    2 Re(H_oe c_xu)`` (the target coefficient is the same in every run after phase
    correction, so it adds none).  Needs the per-run coefficients of at least
    :data:`MIN_SCATTER_RUNS` runs.
    """
    if scatter:
        _check_scatter(data)
    parts = {k: [] for k in ("omega", "y", "a", "b", "h") + (("s_uu", "s_xx", "c_xu") if scatter else ())}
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
        if scatter:
            m = int(data.n_runs)
            du = np.asarray(data.per_run[s]["u"], complex)[:, keep]
            dx = np.asarray(data.per_run[s]["x"], complex)[:, keep]
            du, dx = du - du.mean(axis=0), dx - dx.mean(axis=0)
            n = m * (m - 1.0)
            parts["s_uu"].append(np.sum(np.abs(du) ** 2, axis=0) / n)
            parts["s_xx"].append(np.sum(np.abs(dx) ** 2, axis=0) / n)
            parts["c_xu"].append(np.sum(dx * np.conj(du), axis=0) / n)
    out = {k: np.concatenate(v) for k, v in parts.items()}
    return out


def _check_scatter(data) -> None:
    from hoid.errors import DataError

    data.need_runs(MIN_SCATTER_RUNS, "the run-to-run scatter (weights='sml')")
    ft = np.asarray(data.per_run["t"]["f_t"], complex)
    spread = np.max(np.abs(ft - ft.mean(axis=0)), initial=0.0)
    if spread > 1e-9 * max(np.max(np.abs(ft), initial=0.0), 1e-300):
        raise DataError(f"the run-to-run scatter (weights='sml') needs the same target coefficients in "
                        f"every run (a phase-corrected average); they differ by up to {spread:.3g}")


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
