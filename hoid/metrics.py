"""Performance metrics of identification results (Paper II Eqs. 12–15; App. 7).

Pure functions on arrays:

* :func:`mae` — mean absolute (relative) error of parameter estimates, Eq. 12, percent.
* :func:`vaf` — variance accounted for of a modelled signal, Eq. 15, percent.
* :func:`eps_ol` — open-loop frequency-domain error, Eq. 13.
* :func:`eps_cl` — closed-loop frequency-domain error, Eq. 14.
* :func:`crossover` — crossover frequency and phase margin of an open loop (measured
  points or a model), in one documented branch (:data:`PHASE_MARGIN_BRANCH`);
  :func:`fitted_crossover` — the same for a fitted operator model in its loop;
  :func:`model_open_loops` — target and disturbance open loops of a model (App. 7).

The thesis writes Eqs. 13–14 with squared complex differences; they are read as
squared magnitudes (data/README.md, "Known inconsistencies"), so the errors are real and non-negative.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from hoid.errors import DataError, ParameterError, check_option

__all__ = ["mae", "vaf", "eps_ol", "eps_cl", "Crossover", "NO_CROSSOVER",
           "PHASE_MARGIN_BRANCH", "phase_margin_deg", "crossover", "fitted_crossover", "model_open_loops"]


def _vec(x, names: Sequence[str] | None, what: str) -> np.ndarray:
    if isinstance(x, Mapping):
        if names is None:
            raise ParameterError(f"{what} is a mapping; pass names= (or two mappings)")
        missing = [n for n in names if n not in x]
        if missing:
            raise ParameterError(f"{what} lacks {', '.join(missing)}")
        return np.array([float(x[n]) for n in names])
    return np.asarray(x, dtype=float).reshape(-1)


def mae(estimate, true, names: Sequence[str] | None = None) -> float:
    """Mean absolute error ``(1/n) Σ |θ̂_i − θ_i|/θ_i · 100 %`` (Paper II Eq. 12).

    Parameters
    ----------
    estimate, true : array (n,) or mapping name -> value
        Estimated and true parameters.  With mappings, ``names`` (default: the keys of
        ``true``) selects and orders the parameters.
    names : sequence of str, optional

    Raises
    ------
    ParameterError
        Shape mismatch or a true parameter equal to 0 (relative error undefined).
    """
    if isinstance(true, Mapping) and names is None:
        names = tuple(true)
    e, t = _vec(estimate, names, "estimate"), _vec(true, names, "true")
    if e.shape != t.shape:
        raise ParameterError(f"estimate has {e.size} parameters, true {t.size}")
    if np.any(t == 0):
        i = int(np.flatnonzero(t == 0)[0])
        label = names[i] if names else f"[{i}]"
        raise ParameterError(f"true parameter {label} is 0; its relative error is undefined")
    return float(np.mean(np.abs(e - t) / np.abs(t)) * 100.0)


def vaf(measured, modelled) -> float:
    """Variance accounted for ``(1 − σ²(y − ŷ)/σ²(y))·100 %`` (Paper II Eq. 15).

    ``measured`` and ``modelled`` are either time signals (real; means removed) or
    Fourier coefficients at the same frequencies (complex, no DC; by Parseval the
    variances are proportional to Σ|·|²).
    """
    y = np.asarray(measured)
    yh = np.asarray(modelled)
    if y.shape != yh.shape:
        raise DataError(f"vaf: measured has shape {y.shape}, modelled {yh.shape}")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(yh))):
        raise DataError("vaf: signals contain NaN or infinite values")
    if np.iscomplexobj(y) or np.iscomplexobj(yh):
        num, den = np.sum(np.abs(y - yh) ** 2), np.sum(np.abs(y) ** 2)
    else:
        r = (y - yh) - np.mean(y - yh)
        num, den = np.sum(r**2), np.sum((y - np.mean(y)) ** 2)
    if den == 0:
        raise DataError("vaf: the measured signal has zero variance")
    return float((1.0 - num / den) * 100.0)


def eps_ol(H_ot_est, H_ot_true, H_ox_est, H_ox_true) -> float:
    """``Σ_k |Ĥ_ot − H_ot|² + |Ĥ_ox − H_ox|²`` over the 2N_f frequencies (Paper II Eq. 13)."""
    a, b, c, d = (np.asarray(v, dtype=complex) for v in (H_ot_est, H_ot_true, H_ox_est, H_ox_true))
    if not (a.shape == b.shape == c.shape == d.shape):
        raise DataError(f"eps_ol: shapes differ ({a.shape}, {b.shape}, {c.shape}, {d.shape})")
    return float(np.sum(np.abs(a - b) ** 2 + np.abs(c - d) ** 2))


def eps_cl(H_cl_est, H_cl_true) -> float:
    """``Σ_k |Ĥ_cl,t − H_cl,t|²`` over the target frequencies (Paper II Eq. 14)."""
    a, b = np.asarray(H_cl_est, dtype=complex), np.asarray(H_cl_true, dtype=complex)
    if a.shape != b.shape:
        raise DataError(f"eps_cl: shapes differ ({a.shape}, {b.shape})")
    return float(np.sum(np.abs(a - b) ** 2))


#: Branch of the phase margin, deg: ``φ_m = 180° + ∠H_ol(jω_c)`` is reported in
#: (−90°, 270°].  A compensatory loop's margin (0–90°) and a preview target loop's
#: (up to ≈ 220°: the look-ahead adds phase lead at crossover) both lie well inside it, so
#: the margin of a stable loop never jumps by 360° between subjects or between a
#: measured DF and a fitted model (the cut at ±180° of a (−180°, 180°] convention falls
#: exactly where preview target loops sit).
PHASE_MARGIN_BRANCH: tuple[float, float] = (-90.0, 270.0)


def phase_margin_deg(phase_rad: float) -> float:
    """``180° + phase`` mapped into :data:`PHASE_MARGIN_BRANCH` (−90°, 270°], degrees."""
    pm = 180.0 + float(np.degrees(phase_rad))
    lo, hi = PHASE_MARGIN_BRANCH
    return float(pm - 360.0 * np.ceil((pm - hi) / 360.0))


@dataclass(frozen=True)
class Crossover:
    """Crossover of an open loop.

    Attributes
    ----------
    omega_c : float
        First frequency where |H_ol| falls through 1 (0 dB), rad/s; NaN if none.
    phase_margin : float
        ``180° + ∠H_ol(jω_c)`` in degrees, in the branch :data:`PHASE_MARGIN_BRANCH`
        (−90°, 270°]; NaN if no crossover.
    found : bool
    """

    omega_c: float
    phase_margin: float
    found: bool

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """``{prefix + "omega_c": ..., prefix + "phase_margin": ...}``."""
        return {f"{prefix}omega_c": self.omega_c, f"{prefix}phase_margin": self.phase_margin}


NO_CROSSOVER = Crossover(float("nan"), float("nan"), False)


def _wrap_pi(x):
    return (np.asarray(x) + np.pi) % (2.0 * np.pi) - np.pi


def crossover(omega, H_ol: np.ndarray | Callable[[np.ndarray], np.ndarray], *,
              n_grid: int = 2000) -> Crossover:
    """Crossover frequency and phase margin of an open-loop response.

    The one implementation of the suite, used for measured DFs and fitted models alike.

    Parameters
    ----------
    omega : array (n,)
        Increasing frequencies, rad/s.  With a callable ``H_ol`` only ``omega[0]`` and
        ``omega[-1]`` matter: the response is evaluated on ``n_grid`` log-spaced points
        between them and the crossing refined by Brent's method on ``log|H|``.
    H_ol : array complex (n,) or callable omega -> complex array
        Open-loop frequency response (e.g. ``H_ox·H_ce`` or the target open loop X/E).
        Non-finite or zero points of an array are dropped.
    n_grid : int
        Grid size for a callable.

    Returns
    -------
    Crossover
        The first 0 dB down-crossing.  From points: ``log|H|`` interpolated linearly in
        ``log ω`` between the two points that bracket it, the phase likewise, after
        unwrapping the second point onto the first (the shorter way round).  The margin
        is reported in :data:`PHASE_MARGIN_BRANCH`.
    """
    from scipy.optimize import brentq

    w = np.asarray(omega, dtype=float).reshape(-1)
    fn = H_ol if callable(H_ol) else None
    if fn is not None:
        if w.size < 2 or not (w[0] > 0 and w[-1] > w[0]):
            raise DataError("crossover: omega must give 0 < omega[0] < omega[-1] (rad/s)")
        w = np.geomspace(w[0], w[-1], int(n_grid))
        H = np.asarray(fn(w), dtype=complex)
    else:
        H = np.asarray(H_ol, dtype=complex).reshape(-1)
    if H.shape != w.shape:
        raise DataError(f"crossover: {H.size} response values for {w.size} frequencies")
    if w.size < 2 or np.any(np.diff(w) <= 0) or w[0] <= 0:
        raise DataError("crossover: omega must be > 0 and strictly increasing (rad/s)")
    ok = np.isfinite(H) & (H != 0)
    w, H = w[ok], H[ok]
    if w.size < 2:
        return NO_CROSSOVER
    lm = np.log(np.abs(H))
    idx = np.flatnonzero((lm[:-1] >= 0) & (lm[1:] < 0))
    if not idx.size:
        return NO_CROSSOVER
    i = int(idx[0])
    lw = np.log(w)
    if fn is not None:
        def g(x: float) -> float:
            return float(np.log(np.abs(complex(np.asarray(fn(np.array([np.exp(x)])))[0]))))

        lwc = lw[i] if lm[i] == 0.0 else brentq(g, lw[i], lw[i + 1], xtol=1e-13, rtol=1e-13)
        phc = float(np.angle(complex(np.asarray(fn(np.array([np.exp(lwc)])))[0])))
    else:
        f = lm[i] / (lm[i] - lm[i + 1])
        lwc = lw[i] + f * (lw[i + 1] - lw[i])
        p0 = float(np.angle(H[i]))
        phc = p0 + f * float(_wrap_pi(np.angle(H[i + 1]) - p0))
    return Crossover(float(np.exp(lwc)), phase_margin_deg(phc), True)


def fitted_crossover(plant, model, theta, *, loop: str = "target",
                     omega_range: tuple[float, float] = (0.01, 100.0), n_grid: int = 4000) -> Crossover:
    """Crossover of the loop closed by a fitted operator (App. 7).

    Parameters
    ----------
    plant : ControlledElement
    model : PreviewModel
    theta : parameter vector or mapping (e.g. ``result.params``)
    loop : {"target", "disturbance"}
        ``"target"``: ``X/E = H_ce H_ot/(1 + H_ce H_ox − H_ce H_ot)``;
        ``"disturbance"``: ``H_ox·H_ce`` (:mod:`hoid.models.loop`).
    omega_range : (float, float)
        Search range, rad/s.
    """
    from hoid.models.loop import open_loop_disturbance, open_loop_target

    check_option("loop", loop, ("target", "disturbance"))

    def H(w):
        ce, ox = plant.freqresp(w), model.H_ox(w, theta)
        return open_loop_target(ce, model.H_ot(w, theta), ox) if loop == "target" else open_loop_disturbance(ce, ox)

    return crossover(np.asarray(omega_range, dtype=float), H, n_grid=n_grid)


def model_open_loops(H_ce: np.ndarray, H_ot: np.ndarray, H_ox: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Model open loops ``(X/E, H_ox·H_ce)`` from the plant and operator responses.

    Target: ``X/E = H_ce H_ot/(1 + H_ce H_ox − H_ce H_ot)`` (from ``H_cl,t/(1 − H_cl,t)``);
    disturbance: ``H_ox·H_ce`` (:mod:`hoid.models.loop`).
    """
    from hoid.models.loop import open_loop_disturbance, open_loop_target

    return open_loop_target(H_ce, H_ot, H_ox), open_loop_disturbance(H_ce, H_ox)
