"""Bounded multi-start Nelder–Mead: a plain scipy reference and a batched fast version.

Both implementations minimise the same function in the same unbounded variable and take
the same decisions, so their optima are comparable start by start.

Bounds
------
Bounds are enforced by a smooth change of variable (the sine transform): the simplex
lives in an unbounded ``z`` and the cost is evaluated at

    theta = lo + (hi - lo) * (1 + sin z) / 2,

which lies inside ``[lo, hi]`` for every real ``z``.  Nothing is clipped and no penalty
is added, so the cost surface seen by the simplex is as smooth as the model's; an
optimum on a bound is reached at ``z = ±pi/2`` where the derivative of the map vanishes.

Algorithm (Paper II Sec. III-C)
-------------------------------
``n_starts`` starting points are drawn uniformly inside the bounds with
``numpy.random.default_rng(seed)``.  Each start runs the classical Nelder–Mead simplex
(reflection 1, expansion 2, contraction 1/2, shrink 1/2; the rules of
``scipy.optimize.minimize(method="Nelder-Mead")``) from an axis-aligned initial simplex
of edge ``initial_step`` in ``z``.  A start stops when the simplex is smaller than
``xatol`` in ``z`` and its cost spread is below ``fatol`` (scipy's test), or after
``maxiter`` iterations (default ``200·n``, MATLAB fminsearch's and scipy's default).
Optionally the best start is polished: Nelder–Mead is restarted from it with a fresh
simplex and tight tolerances until the cost stops improving.

* ``implementation="reference"`` loops over the starts and calls
  ``scipy.optimize.minimize(method="Nelder-Mead")`` for each (initial simplex passed
  explicitly, ``maxfev`` unlimited so that only ``maxiter`` and the tolerances stop it).
* ``implementation="fast"`` has two engines that take exactly scipy's decisions:

  - ``compiled`` (used when the cost offers it: :class:`hoid.nm.cost.Cost` with the
    compiled backend) runs each start in a numba loop fused with the compiled cost —
    no Python per iteration, no temporaries; optionally threaded over starts.
  - ``batch`` advances all starts at once with numpy for any batched cost: every
    iteration evaluates the reflected points of all running starts in **one** call,
    then the expansion/contraction points of those that need one in a second call,
    and shrinks in a third (rare); vertex bookkeeping is vectorised over starts.

  Start by start both engines reproduce the reference's iterations (tested bitwise on
  Rosenbrock and to rounding on the model costs).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np
from scipy.optimize import minimize

from hoid.errors import ParameterError, check_option

__all__ = [
    "BoxTransform",
    "MultiStartResult",
    "multistart_nm",
    "nelder_mead_batch",
    "draw_starts",
]

BatchCost = Callable[[np.ndarray], np.ndarray]  # (B, n) -> (B,)

# classical coefficients (scipy's non-adaptive defaults)
_RHO, _CHI, _PSI, _SIGMA = 1.0, 2.0, 0.5, 0.5


class BoxTransform:
    """Sine map between an unbounded ``z`` and ``theta`` in ``[lower, upper]``.

    Parameters
    ----------
    lower, upper : array_like, shape (n,)
        Bounds; ``lower < upper`` elementwise, both finite.
    names : sequence of str, optional
        Parameter names used in error messages.
    """

    def __init__(self, lower: Sequence[float], upper: Sequence[float],
                 names: Sequence[str] | None = None) -> None:
        lo = np.asarray(lower, dtype=float).ravel()
        hi = np.asarray(upper, dtype=float).ravel()
        names = tuple(names) if names is not None else tuple(f"x[{i}]" for i in range(lo.size))
        if lo.shape != hi.shape or len(names) != lo.size:
            raise ParameterError(
                f"bounds: lower has {lo.size} entries, upper {hi.size}, names {len(names)}; "
                "they must have the same length")
        for i, n in enumerate(names):
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i])) or not lo[i] < hi[i]:
                raise ParameterError(
                    f"bounds of {n}: lower={lo[i]!r}, upper={hi[i]!r}; need finite lower < upper")
        self.lower, self.upper, self.names = lo, hi, names
        self._half = 0.5 * (hi - lo)

    @property
    def n(self) -> int:
        """Number of parameters."""
        return self.lower.size

    def to_theta(self, z: np.ndarray) -> np.ndarray:
        """Map unbounded ``z`` (..., n) to bounded parameters (..., n)."""
        return self.lower + self._half * (1.0 + np.sin(z))

    def to_z(self, theta: np.ndarray) -> np.ndarray:
        """Inverse map; ``theta`` must lie inside the bounds (checked)."""
        theta = np.asarray(theta, dtype=float)
        self.check_inside(theta)
        u = np.clip((theta - self.lower) / self._half - 1.0, -1.0, 1.0)
        return np.arcsin(u)

    def check_inside(self, theta: np.ndarray, what: str = "start") -> None:
        """Raise :class:`ParameterError` naming the first parameter outside the bounds."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape[-1] != self.n:
            raise ParameterError(
                f"{what} has {theta.shape[-1]} parameters, expected {self.n} ({', '.join(self.names)})")
        bad = ~np.isfinite(theta) | (theta < self.lower) | (theta > self.upper)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ParameterError(
                f"{what} {row}: {self.names[col]}={float(theta[row, col])!r} lies outside its bounds "
                f"[{self.lower[col]:g}, {self.upper[col]:g}]")


def draw_starts(transform: BoxTransform, n_starts: int, seed: int | None) -> np.ndarray:
    """``n_starts`` parameter vectors uniform inside the bounds, shape (n_starts, n)."""
    if int(n_starts) != n_starts or n_starts < 1:
        raise ParameterError(f"starts={n_starts!r}; need a positive integer")
    rng = np.random.default_rng(seed)
    u = rng.random((int(n_starts), transform.n))
    return transform.lower + u * (transform.upper - transform.lower)


@dataclass(frozen=True)
class MultiStartResult:
    """Outcome of :func:`multistart_nm`.

    Attributes
    ----------
    x : ndarray (n,)
        Best parameter vector (bounded space).
    fun : float
        Its cost.
    x_starts, f_starts : ndarray (n_starts, n), (n_starts,)
        Final point and cost of every start (before polishing).
    converged_starts : ndarray of bool (n_starts,)
        Whether each start met the tolerances before ``maxiter``.
    nit_starts : ndarray of int (n_starts,)
        Iterations of each start.
    nfev : int
        Cost evaluations of all starts and the polish together.
    best_start : int
        Index of the start whose result was best.
    converged : bool
        Whether the best start (and its polish, when done) converged.
    message : str
        Human-readable summary.
    wall_time : float
        s.
    implementation : str
    x0 : ndarray (n_starts, n)
        The starting points.
    """

    x: np.ndarray
    fun: float
    x_starts: np.ndarray
    f_starts: np.ndarray
    converged_starts: np.ndarray
    nit_starts: np.ndarray
    nfev: int
    best_start: int
    converged: bool
    message: str
    wall_time: float
    implementation: str
    x0: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))


def _initial_simplices(z0: np.ndarray, step: float) -> np.ndarray:
    """Axis-aligned simplices, shape (B, n+1, n): vertex 0 = z0, vertex k = z0 + step e_k."""
    B, n = z0.shape
    sim = np.repeat(z0[:, None, :], n + 1, axis=1)
    idx = np.arange(n)
    sim[:, idx + 1, idx] += step
    return sim


def nelder_mead_batch(fz: BatchCost, sim: np.ndarray, *, xatol: float, fatol: float,
                      maxiter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Run Nelder–Mead on B simplices at once.

    Parameters
    ----------
    fz : callable (m, n) -> (m,)
        Batched cost in the unbounded variable.
    sim : ndarray (B, n+1, n)
        Initial simplices.
    xatol, fatol : float
        scipy's convergence test (absolute, on the sorted simplex).
    maxiter : int
        Iteration limit per simplex (scipy counts from 1, so at most ``maxiter - 1``
        iterations are performed, as there).

    Returns
    -------
    x, f : ndarray (B, n), (B,)
        Best vertex and its cost.
    nit : ndarray of int (B,)
    converged : ndarray of bool (B,)
    nfev : int
        Total cost evaluations.
    """
    sim = np.array(sim, dtype=float)
    B, n1, n = sim.shape
    fsim = np.asarray(fz(sim.reshape(B * n1, n)), dtype=float).reshape(B, n1)
    nfev = B * n1
    order = np.argsort(fsim, axis=1, kind="stable")
    fsim = np.take_along_axis(fsim, order, axis=1)
    sim = np.take_along_axis(sim, order[:, :, None], axis=1)

    out_x = np.empty((B, n))
    out_f = np.empty(B)
    out_nit = np.ones(B, dtype=int)
    out_conv = np.zeros(B, dtype=bool)
    ids = np.arange(B)  # original index of each working row
    it = 1
    while ids.size:
        # -- finished simplices leave the working set (scipy's tests, in its order)
        conv = (np.abs(sim[:, 1:] - sim[:, :1]).max(axis=(1, 2)) <= xatol) & (
            np.abs(fsim[:, :1] - fsim[:, 1:]).max(axis=1) <= fatol)
        done = conv | (it >= maxiter)
        if done.any():
            d = ids[done]
            out_x[d] = sim[done, 0]
            out_f[d] = fsim[done].min(axis=1)
            out_nit[d] = it
            out_conv[d] = conv[done] & (it < maxiter)  # scipy reports maxiter first
            keep = ~done
            ids, sim, fsim = ids[keep], sim[keep], fsim[keep]
            if not ids.size:
                break
        m = ids.size
        worst = sim[:, -1]
        xbar = np.add.reduce(sim[:, :-1], axis=1) / n
        xr = (1 + _RHO) * xbar - _RHO * worst
        fr = np.asarray(fz(xr), dtype=float)
        nfev += m
        f0, fn1, fw = fsim[:, 0], fsim[:, -2], fsim[:, -1]
        case_e = fr < f0                      # expansion
        case_r = ~case_e & (fr < fn1)         # accept reflection
        case_c = ~case_e & ~case_r & (fr < fw)  # outside contraction
        case_i = ~case_e & ~case_r & ~case_c  # inside contraction
        # second point: same expressions as scipy, selected per simplex
        a = np.where(case_e, 1 + _RHO * _CHI, np.where(case_c, 1 + _PSI * _RHO, 1 - _PSI))
        b = np.where(case_e, -_RHO * _CHI, np.where(case_c, -_PSI * _RHO, _PSI))
        need = ~case_r
        new_x = xr.copy()
        new_f = fr.copy()
        shrink = np.zeros(m, dtype=bool)
        if need.any():
            k = np.flatnonzero(need)
            x2 = a[k, None] * xbar[k] + b[k, None] * worst[k]
            f2 = np.asarray(fz(x2), dtype=float)
            nfev += k.size
            ce, cc, ci = case_e[k], case_c[k], case_i[k]
            take2 = (ce & (f2 < fr[k])) | (cc & (f2 <= fr[k])) | (ci & (f2 < fw[k]))
            shrink[k] = (cc | ci) & ~take2
            t = k[take2]
            new_x[t] = x2[take2]
            new_f[t] = f2[take2]
        ok = ~shrink
        sim[ok, -1] = new_x[ok]
        fsim[ok, -1] = new_f[ok]
        if shrink.any():
            s = np.flatnonzero(shrink)
            best = sim[s, :1]
            sim[s, 1:] = best + _SIGMA * (sim[s, 1:] - best)
            fs = np.asarray(fz(sim[s, 1:].reshape(-1, n)), dtype=float).reshape(s.size, n1 - 1)
            nfev += fs.size
            fsim[s, 1:] = fs
        it += 1
        order = np.argsort(fsim, axis=1, kind="stable")
        fsim = np.take_along_axis(fsim, order, axis=1)
        sim = np.take_along_axis(sim, order[:, :, None], axis=1)
    return out_x, out_f, out_nit, out_conv, nfev


def _reference_runs(fz_scalar: Callable[[np.ndarray], float], sims: np.ndarray, *, xatol: float,
                    fatol: float, maxiter: int):
    B, n1, n = sims.shape
    xs, fs = np.empty((B, n)), np.empty(B)
    nit, conv = np.empty(B, dtype=int), np.empty(B, dtype=bool)
    nfev = 0
    for i in range(B):
        r = minimize(fz_scalar, sims[i, 0], method="Nelder-Mead",
                     options={"initial_simplex": sims[i], "xatol": xatol, "fatol": fatol,
                              "maxiter": maxiter, "maxfev": np.inf})
        xs[i], fs[i], nit[i], conv[i] = r.x, r.fun, r.nit, r.status == 0
        nfev += r.nfev
    return xs, fs, nit, conv, nfev


def _runner(cost, tr: BoxTransform, implementation: str, engine: str, threads: int,
            fz: Callable, fz_scalar: Callable):
    """The engine that runs a stack of simplices, ``run(simplices, xatol, fatol, maxiter)
    -> (x, f, nit, converged, nfev)``, and its name (compiled, batch or scipy)."""
    compiled = getattr(cost, "nm_runner", None)
    compiled = compiled(tr.lower, tr.upper, threads) if (compiled and implementation == "fast"
                                                and engine in ("auto", "compiled")) else None
    if engine == "compiled" and compiled is None and implementation == "fast":
        raise ParameterError("engine='compiled' needs a cost with a compiled backend "
                             "(hoid.nm.cost.Cost(..., backend='compiled'))")
    if compiled is not None:
        return compiled, "compiled"
    if implementation == "fast":
        return (lambda s, xa, fa, mi: nelder_mead_batch(fz, s, xatol=xa, fatol=fa, maxiter=mi)), "batch"
    return (lambda s, xa, fa, mi: _reference_runs(fz_scalar, s, xatol=xa, fatol=fa, maxiter=mi)), "scipy"


def _polish(run: Callable, zbest: np.ndarray, fbest: float, cbest: bool, *, rounds: int,
            step: float, xatol: float, fatol: float, maxiter: int):
    """Restart from the best start with a fresh, smaller simplex (edge ``step`` in ``z``)
    until the cost stops decreasing; returns ``(z, f, converged, nfev)``."""
    nfev = 0
    for _ in range(rounds):
        s = _initial_simplices(zbest[None, :], step)
        px, pf, _, pc, pn = run(s, xatol, fatol, maxiter)
        nfev += pn
        if not pf[0] < fbest:
            break
        improved = fbest - pf[0]
        zbest, fbest, cbest = px[0].copy(), float(pf[0]), bool(pc[0]) or cbest
        if improved <= 1e-12 * max(abs(fbest), 1e-300):
            break
    return zbest, fbest, cbest, nfev


def multistart_nm(cost: BatchCost, lower: Sequence[float], upper: Sequence[float], *,
                  names: Sequence[str] | None = None, starts: int = 100,
                  seed: int | None = 0, x0: np.ndarray | None = None,
                  implementation: Literal["fast", "reference"] = "fast",
                  xatol: float = 1e-4, fatol: float = 1e-4, maxiter: int | None = None,
                  initial_step: float = 0.1, polish: bool = True,
                  polish_rounds: int = 10, polish_xatol: float = 1e-9,
                  polish_fatol: float = 1e-14,
                  engine: Literal["auto", "batch", "compiled"] = "auto",
                  threads: int = 1) -> MultiStartResult:
    """Bounded multi-start Nelder–Mead (see the module docstring).

    Parameters
    ----------
    cost : callable (B, n) -> (B,)
        Cost of a batch of parameter vectors (bounded space).  Must return finite
        values; non-finite values are treated as ``inf`` (never accepted).
    lower, upper : array_like (n,)
        Parameter bounds.
    names : sequence of str, optional
        Parameter names for messages.
    starts : int
        Number of random starts (ignored when ``x0`` is given).
    seed : int or None
        Seed of the random starts.
    x0 : array_like (n,) or (m, n), optional
        Explicit start(s); each must lie inside the bounds.
    implementation : {"fast", "reference"}
        Batched numpy version or the plain loop over ``scipy.optimize.minimize``.
    xatol, fatol : float
        Convergence tolerances (``z`` units and cost units).
    maxiter : int, optional
        Iterations per start; default ``200·n``.
    initial_step : float
        Edge of the initial simplex in ``z`` (0.1 ≈ 5 % of the bound width at mid-range).
    polish : bool
        Restart from the best start with tight tolerances.
    polish_rounds : int
        Maximum number of polish restarts.
    engine : {"auto", "batch", "compiled"}
        For ``implementation="fast"``: ``compiled`` runs each start in a numba loop fused
        with the cost (only for costs that offer ``nm_runner``, i.e. the compiled
        backend of :class:`hoid.nm.cost.Cost`); ``batch`` advances all starts together
        with numpy and works with any batched cost; ``auto`` picks compiled when offered.
    threads : int
        Threads of the compiled engine (starts are independent, so the result does not
        depend on it); default 1.
    polish_xatol, polish_fatol : float
        Tolerances of the polish (the costs of this package are normalised by the data
        energy, so 1e-14 is a relative cost change).

    Returns
    -------
    MultiStartResult
    """
    check_option("engine", engine, ("auto", "batch", "compiled"))
    check_option("implementation", implementation, ("fast", "reference"))
    tr = BoxTransform(lower, upper, names)
    n = tr.n
    if x0 is not None:
        theta0 = np.atleast_2d(np.asarray(x0, dtype=float))
        tr.check_inside(theta0, "start")
    else:
        theta0 = draw_starts(tr, starts, seed)
    if not initial_step > 0:
        raise ParameterError(f"initial_step={initial_step!r}; need > 0")
    maxiter = 200 * n if maxiter is None else int(maxiter)
    if maxiter < 1:
        raise ParameterError(f"maxiter={maxiter!r}; need >= 1")

    def fz(z: np.ndarray) -> np.ndarray:
        f = np.asarray(cost(tr.to_theta(np.atleast_2d(z))), dtype=float).ravel()
        return np.where(np.isfinite(f), f, np.inf)

    def fz_scalar(z: np.ndarray) -> float:
        return float(fz(z[None, :])[0])

    t0 = time.perf_counter()
    sims = _initial_simplices(tr.to_z(theta0), initial_step)
    run, engine_used = _runner(cost, tr, implementation, engine, threads, fz, fz_scalar)
    xs, fs, nit, conv, nfev = run(sims, xatol, fatol, maxiter)
    best = int(np.argmin(fs))
    zbest, fbest, cbest = xs[best].copy(), float(fs[best]), bool(conv[best])
    msg = f"{int(conv.sum())}/{conv.size} starts converged (xatol={xatol:g}, fatol={fatol:g}, maxiter={maxiter})"
    if polish:
        zbest, fbest, cbest, pn = _polish(run, zbest, fbest, cbest, rounds=int(polish_rounds),
                                          step=initial_step * 0.1, xatol=polish_xatol,
                                          fatol=polish_fatol, maxiter=maxiter)
        nfev += pn
        msg += "; best start polished"
    wall = time.perf_counter() - t0
    return MultiStartResult(
        x=tr.to_theta(zbest), fun=fbest, x_starts=tr.to_theta(xs), f_starts=fs,
        converged_starts=conv, nit_starts=nit, nfev=int(nfev), best_start=best,
        converged=cbest, message=msg, wall_time=wall, implementation=f"{implementation}/{engine_used}",
        x0=theta0)
