"""How sure a fit is: parameters at their bounds and per-parameter standard errors.

The sources of a standard error, named in ``IdentificationResult.uncertainty_method``:

``"gauss-newton"``
    The local curvature of the least-squares cost at the optimum.  With the weighted
    real residual vector ``r(θ) = √W·[Re ε; Im ε]`` (m real rows, p parameters) and its
    Jacobian ``J = ∂r/∂θ`` (central differences), the Gauss–Newton / Fisher
    approximation of the estimate's covariance is

        cov(θ̂) ≈ s²·(JᵀJ)⁻¹,   s² = rᵀr / (m − p),

    i.e. the residual variance scaled by the inverse information.  It assumes
    independent residuals of equal variance (after the weights) and a cost that is
    locally quadratic; it is free (one Jacobian) and every method reports it.  A
    direction the data do not determine (singular ``JᵀJ``) gets an infinite error.
``"jackknife"``, ``"combined"``
    From the spread of the estimates over the runs of a condition (the method refitted
    once per left-out run), alone or together with the curvature: the leave-one-run-out
    fits live in :mod:`hoid.identify.resampling`, which also gives the held-out
    validation VAF from the same fits.
``"bootstrap"``
    From refits on data simulated from the fit with the measured remnant
    (:mod:`hoid.identify.bootstrap`): the method's own error, bias included, were the
    operator the fitted model.

A parameter is *at a bound* when its estimate lies on, or within 1 % of the range from,
a bound of the search space: the estimate then says more about the bound than about the
operator, and its standard error (from the curvature) is not a confidence statement.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["AT_BOUND_FRACTION", "at_bound", "curvature_stderr", "gauss_newton_stderr"]

#: Fraction of a parameter's range within which an estimate counts as "at the bound".
AT_BOUND_FRACTION = 0.01


def at_bound(params: Mapping[str, float], bounds: Mapping[str, tuple[float, float]], *,
             fraction: float = AT_BOUND_FRACTION) -> tuple[str, ...]:
    """Names of the parameters within ``fraction`` of their range from a bound.

    Parameters without an entry in ``bounds`` (e.g. SSID's K_f, found in closed form)
    are never flagged.
    """
    out = []
    for name, v in params.items():
        if name not in bounds:
            continue
        lo, hi = (float(b) for b in bounds[name])
        tol = fraction * (hi - lo)
        if v <= lo + tol or v >= hi - tol:
            out.append(name)
    return tuple(out)


def gauss_newton_stderr(residuals: Callable[[np.ndarray], np.ndarray], theta: Sequence[float],
                        names: Sequence[str], scale: Sequence[float]) -> tuple[dict[str, float], int]:
    """Gauss–Newton standard errors of ``theta`` (see the module docstring).

    Parameters
    ----------
    residuals : callable
        ``theta (n,) -> r (m,)``: the weighted **real** residual vector whose sum of
        squares is the (unnormalised) cost.
    theta : array_like (n,)
        The optimum.
    names : sequence of str
        Parameter names.
    scale : array_like (n,)
        Typical size of each parameter (its bound range); the finite-difference step is
        ``1e-6·scale``, small against every range and large against rounding.

    Returns
    -------
    stderr : dict name -> float
        Standard error in the parameter's unit (``inf`` for undetermined directions).
    dof : int
        ``m − p``: degrees of freedom of the residual variance (``stderr`` is empty when
        it is not positive).
    """
    theta = np.asarray(theta, dtype=float)
    r0 = np.asarray(residuals(theta), dtype=float)
    m, p = r0.size, theta.size
    dof = m - p
    if dof <= 0:
        return {}, dof
    J = np.empty((m, p))
    for i in range(p):
        h = 1e-6 * float(scale[i])
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        J[:, i] = (np.asarray(residuals(tp)) - np.asarray(residuals(tm))) / (2 * h)
    s2 = float(r0 @ r0) / dof
    # scale columns so that the pseudo-inverse's cut-off is relative to each parameter
    cn = np.linalg.norm(J, axis=0)
    good = cn > 0
    se = np.full(p, np.inf)
    if good.any():
        Js = J[:, good] / cn[good]
        u, sv, vt = np.linalg.svd(Js, full_matrices=False)
        ok = sv > 1e-10 * sv[0]
        if ok.all():
            cov = (vt.T / sv ** 2) @ vt
            se[good] = np.sqrt(s2 * np.diag(cov)) / cn[good]
        else:
            # rank-deficient: determined combinations only; the undetermined directions
            # make every parameter that loads on them infinitely uncertain
            null = vt[~ok]
            loads = np.abs(null).max(axis=0) > 1e-8
            cov = (vt[ok].T / sv[ok] ** 2) @ vt[ok]
            sg = np.sqrt(s2 * np.diag(cov)) / cn[good]
            sg[loads] = np.inf
            se[good] = sg
    return {n: float(v) for n, v in zip(names, se)}, dof


def curvature_stderr(cost, theta, spec) -> tuple[dict[str, float], int]:
    """Gauss–Newton standard errors of a fit of ``cost`` at ``theta``
    (:func:`hoid.identify.uncertainty.gauss_newton_stderr`): the weighted real and
    imaginary residuals of the rows with non-zero weight are the observations."""
    w = np.sqrt(cost.rows.weight)
    use = w > 0

    def res(th: np.ndarray) -> np.ndarray:
        e = cost.residuals(th[None, :])[0][use] * w[use]
        return np.concatenate([e.real, e.imag])

    scale = np.asarray(spec.upper) - np.asarray(spec.lower)
    return gauss_newton_stderr(res, theta, spec.names, scale)
