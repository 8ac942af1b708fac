"""The Nelder–Mead identification methods (Paper II Table I; App. Table 8.1).

=========  ==========  =========================================  ====================
name       forcing     cost-function data (Paper II Eq.)          frequencies
=========  ==========  =========================================  ====================
CLDF_t     f_t         X/F_t (Eqs. 1–2)                           ω_t
CLDF_td    f_t, f_d    X/F_t and X/F_d (Eqs. 3–4)                 ω_t; ω_d
OLDF       f_t, f_d    H_ot^DF, H_ox^DF, multi-loop FC (Eqs. 5–7) ω_t ∪ ω_d (outer 0)
U1_t       f_t         U (Eq. 8)                                  ω_t
U2_td      f_t, f_d    U (Eq. 8)                                  ω_t ∪ ω_d
U1_n       f_t         U (Eq. 8)                                  ω_t ∪ ω_n ≤ ω_max
U2_n       f_t, f_d    U (Eq. 8)                                  ω_t ∪ ω_d ∪ ω_n ≤ ω_max
=========  ==========  =========================================  ====================

``U_mod = H_ot F_t − H_ox X`` uses the measured coefficients of f_t and x at every
frequency (f_t is ~0 off ω_t, so at ω_d and ω_n only the feedback path is fitted).
``ω_max`` defaults to the highest forcing frequency of the data.  Methods that need the
disturbance refuse data without it.  The model is the reduced prefilter preview model
matching the data's plant and preview time (:func:`hoid.models.operator.model_for_plant`),
its bounds Paper II Table III (``model.spec``) unless ``bounds`` overrides some.

Weights ``W_k`` default to 1 at every row (the thesis does not state others), except
OLDF's outer, extrapolated points, which get 0 (Prelim. Sec. 7.3.4).  ``weights`` may be
``"uniform"``, ``"inverse_omega"`` (W = 1/ω, flattens the emphasis on high frequencies),
a callable ``omega -> W`` or an array with one weight per row (rows ordered as the
method lists them: ω_t block first, then ω_d, then ω_n; OLDF: ω_t ∪ ω_d sorted, H_ot rows
then H_ox rows).

Every method is registered by exact name (``hoid.identify.get_method("U2_td")``) as
``fn(data, **options) -> IdentificationResult``; the options are those of
:func:`identify`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np

from hoid.errors import DataError, ParameterError
from hoid.identify.bounds import BOUNDS_SOURCE, task_spec
from hoid.identify.registry import keyword_options, register
from hoid.identify.result import IdentificationResult
from hoid.identify.uncertainty import at_bound, gauss_newton_stderr
from hoid.metrics import vaf
from hoid.models.operator import PreviewModel, model_for_plant
from hoid.models.plants import OPERATOR_PLANT_KINDS
from hoid.nm.cost import KINDS, Cost, CostRows
from hoid.multiloop import multiloop_fc
from hoid.nm.optimizer import multistart_nm

__all__ = ["METHODS", "MethodInfo", "identify", "build_rows", "default_model", "vaf_of"]

_K = {k: i for i, k in enumerate(KINDS)}


@dataclass(frozen=True)
class MethodInfo:
    """Static description of one method."""

    name: str
    needs_disturbance: bool
    data_used: str


METHODS: dict[str, MethodInfo] = {m.name: m for m in (
    MethodInfo("CLDF_t", False, "H_cl,t = X/F_t at omega_t"),
    MethodInfo("CLDF_td", True, "H_cl,t = X/F_t at omega_t and H_cl,d = X/F_d at omega_d"),
    MethodInfo("OLDF", True, "H_ot and H_ox (multi-loop FC) at omega_t and omega_d, outer points weight 0"),
    MethodInfo("U1_t", False, "U at omega_t"),
    MethodInfo("U2_td", True, "U at omega_t and omega_d"),
    MethodInfo("U1_n", False, "U at omega_t and remnant frequencies omega_n <= omega_max"),
    MethodInfo("U2_n", True, "U at omega_t, omega_d and remnant frequencies omega_n <= omega_max"),
)}


def default_model(data) -> PreviewModel:
    """Reduced preview model for the data's plant kind and preview time."""
    kind = data.plant.kind
    if kind not in OPERATOR_PLANT_KINDS:
        raise DataError(f"plant kind {kind!r} has no standard operator equalisation; pass model=")
    return model_for_plant(kind, data.preview_time)


def _c(data, sig: str, s: str) -> np.ndarray:
    return np.asarray(data.coef(sig, s), dtype=complex)


def _check_set(data, s: str, method: str) -> None:
    w = np.asarray(data.omega(s), dtype=float)
    for sig in ("f_t", "f_d", "u", "x"):
        v = _c(data, sig, s)
        if v.shape != w.shape:
            raise DataError(f"{method}: {sig} at omega_{s} has {v.size} values but omega_{s} has "
                            f"{w.size} frequencies (mismatched frequency vectors)")
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataError(f"{method}: {sig} at omega_{s}[{i}] = {w[i]:g} rad/s is {v[i].item()!r} "
                            "(not finite); repair or drop that frequency")
    if w.size == 0 and s == "t":
        raise DataError(f"{method}: the data have no target frequencies (omega_t is empty)")


def _u_rows(data, sets: Sequence[str], omega_max: float | None) -> dict[str, np.ndarray]:
    parts = {k: [] for k in ("omega", "y", "a", "b", "h")}
    ft_scale = float(np.max(np.abs(_c(data, "f_t", "t")), initial=0.0))
    for s in sets:
        w = np.asarray(data.omega(s), dtype=float)
        keep = np.ones(w.size, bool) if (s != "n" or omega_max is None) else (w <= omega_max)
        parts["omega"].append(w[keep])
        parts["y"].append(_c(data, "u", s)[keep])
        ft = _c(data, "f_t", s)[keep]
        if s != "t":
            # f_t has no power off ω_t by design; what the DFT leaves there is rounding
            # residue (~1e-16 of the target amplitudes): exact zeros let the kernel skip
            # the prefilter at those rows.  Larger values (a leaking target) are kept.
            ft = np.where(np.abs(ft) <= 1e-12 * ft_scale, 0.0, ft)
        parts["a"].append(ft)
        parts["b"].append(-_c(data, "x", s)[keep])
        parts["h"].append(np.asarray(data.k[s])[keep])
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["kind"] = np.full(out["omega"].size, _K["U"])
    return out


def _weights(weights, omega: np.ndarray, base: np.ndarray, method: str) -> np.ndarray:
    if weights is None or (isinstance(weights, str) and weights == "uniform"):
        w = np.ones_like(omega)
    elif isinstance(weights, str) and weights == "inverse_omega":
        w = 1.0 / omega
    elif isinstance(weights, str):
        raise ParameterError(f"weights={weights!r} is not allowed; choose 'uniform', 'inverse_omega', "
                             "a callable of omega (rad/s) or an array with one weight per row")
    elif callable(weights):
        w = np.asarray(weights(omega.copy()), dtype=float)
        if w.shape != omega.shape:
            raise ParameterError(f"{method}: weights(omega) returned shape {w.shape}, expected {omega.shape}")
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != omega.shape:
            raise ParameterError(f"{method}: weights has {w.size} entries; this method fits "
                                 f"{omega.size} rows")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ParameterError(f"{method}: weights must be finite and >= 0")
    return w * base


def build_rows(method: str, data, *, weights=None, omega_max: float | None = None,
               interpolation: Literal["linear", "polar"] = "linear") -> CostRows:
    """The cost rows of ``method`` on ``data`` (see the module table)."""
    if method not in METHODS:
        raise ParameterError(f"unknown NM method {method!r}; valid: {', '.join(METHODS)}")
    info = METHODS[method]
    if info.needs_disturbance and not data.has_disturbance:
        raise DataError(f"{method} needs data with a disturbance forcing function f_d (two forcing "
                        f"functions); these data have none. Single-forcing methods: "
                        f"{', '.join(m for m, i in METHODS.items() if not i.needs_disturbance)}")
    sets = ["t"] + (["d"] if data.has_disturbance else [])
    for s in sets + (["n"] if method.endswith("_n") else []):
        _check_set(data, s, method)
    if omega_max is None:
        omega_max = float(max(np.max(data.omega(s)) for s in sets))
    elif not omega_max > 0:
        raise ParameterError(f"omega_max={omega_max!r} rad/s must be > 0")
    wb = 2.0 * np.pi / data.base_period
    if method in ("U1_t", "U2_td", "U1_n", "U2_n"):
        use = {"U1_t": ["t"], "U2_td": ["t", "d"], "U1_n": ["t", "n"], "U2_n": ["t", "d", "n"]}[method]
        r = _u_rows(data, use, omega_max)
        base = np.ones(r["omega"].size)
        om, kind, y, a, b, h = r["omega"], r["kind"], r["y"], r["a"], r["b"], r["h"]
    elif method in ("CLDF_t", "CLDF_td"):
        use = ["t"] + (["d"] if method == "CLDF_td" else [])
        om_l, y_l, kd_l, h_l = [], [], [], []
        for s in use:
            w = np.asarray(data.omega(s), dtype=float)
            F = _c(data, "f_t" if s == "t" else "f_d", s)
            if np.any(F == 0):
                raise DataError(f"{method}: the forcing function has no power at some omega_{s}; "
                                "the closed-loop DF X/F is undefined there")
            om_l.append(w)
            y_l.append(_c(data, "x", s) / F)
            kd_l.append(np.full(w.size, _K["CLt" if s == "t" else "CLd"]))
            h_l.append(np.asarray(data.k[s]))
        om, y, kind, h = (np.concatenate(v) for v in (om_l, y_l, kd_l, h_l))
        a = np.asarray(data.plant.freqresp(om), dtype=complex)
        b = np.zeros_like(a)
        base = np.ones(om.size)
    else:  # OLDF
        w2, Hot, Hox, wk = multiloop_fc(data, interpolation)
        hh = np.rint(w2 / wb).astype(np.int64)
        om = np.concatenate([w2, w2])
        y = np.concatenate([Hot, Hox])
        kind = np.concatenate([np.full(w2.size, _K["OLt"]), np.full(w2.size, _K["OLx"])])
        h = np.concatenate([hh, hh])
        a = np.zeros_like(y)
        b = np.zeros_like(y)
        base = np.concatenate([wk, wk])
        if not np.all(np.isfinite(y)):
            raise DataError("OLDF: the multi-loop FC describing functions are not finite")
    W = _weights(weights, om, base, method)
    harmonic_ok = np.allclose(h * wb, om, rtol=1e-9, atol=0.0)
    return CostRows(kind=np.asarray(kind, np.int64), omega=om, y=y, a=a, b=b, weight=W,
                    harmonic=np.asarray(h, np.int64) if harmonic_ok else None,
                    omega_base=wb if harmonic_ok else 0.0)


def vaf_of(data, model: PreviewModel, theta, *, frequencies: Literal["forcing", "all"] = "all",
           omega_max: float | None = None) -> float:
    """VAF of ``U_mod = H_ot F_t − H_ox X`` against U (Paper II Eq. 15), percent.

    ``frequencies="all"`` uses ω_t, ω_d and the remnant frequencies up to ``omega_max``
    (default: the highest forcing frequency); ``"forcing"`` only ω_t and ω_d.  Variances
    are sums of squared coefficient magnitudes (Parseval).
    """
    sets = ["t"] + (["d"] if data.has_disturbance else [])
    if omega_max is None:
        omega_max = float(max(np.max(data.omega(s)) for s in sets))
    if frequencies == "all":
        sets = sets + ["n"]
    elif frequencies != "forcing":
        raise ParameterError(f"vaf frequencies={frequencies!r}; choose 'forcing' or 'all'")
    r = _u_rows(data, sets, omega_max)
    theta = np.asarray(theta, dtype=float)
    Umod = model.H_oe(r["omega"], theta) * (model.H_op(r["omega"], theta) * r["a"] + r["b"])
    if not np.any(r["y"]) or not np.all(np.isfinite(Umod)):
        return float("nan")  # no measured power, or a model without a finite response
    return vaf(r["y"], Umod)  # the suite's one VAF (hoid.metrics)


def identify(method: str, data, *, starts: int = 100, seed: int | None = 0, weights=None,
             model: PreviewModel | None = None, bounds: Mapping[str, tuple[float, float]] | None = None,
             x0: Sequence[float] | Mapping[str, float] | None = None,
             implementation: Literal["fast", "reference"] = "fast",
             backend: Literal["compiled", "numpy"] | None = None, polish: bool = False,
             omega_max: float | None = None, interpolation: Literal["linear", "polar"] = "linear",
             maxiter: int | None = None, xatol: float = 1e-4, fatol: float = 1e-4,
             initial_step: float = 0.1, threads: int = 1,
             engine: Literal["auto", "batch", "compiled"] = "auto",
             vaf_frequencies: Literal["forcing", "all"] = "all") -> IdentificationResult:
    """Identify the preview-model parameters with one NM method.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    data : FrequencyData
    starts, seed : int
        Random multi-start (default 100 starts, seed 0).
    weights : see module docstring
    model : PreviewModel, optional
        Default :func:`default_model`.
    bounds : mapping name -> (lower, upper), optional
        Overrides of the task's bounds (Paper II Table III with τ_f at most the data's
        preview time, :func:`hoid.identify.bounds.task_spec`).
    x0 : vector or mapping, optional
        Explicit single start instead of random ones; must lie inside the bounds.
    implementation : {"fast", "reference"}
        Batched Nelder–Mead or the plain scipy loop (same cost, same bounds treatment).
    backend : {"compiled", "numpy"}, optional
        Cost evaluation; default "compiled" for fast and "numpy" for reference.
    polish : bool
        Polish the best start (see :func:`hoid.nm.optimizer.multistart_nm`).  Default
        False: the thesis ran multi-start fminsearch without a polish step (Paper II
        Sec. III-C), and the polish changes the answer on ill-determined fits.
    omega_max : float, optional
        Highest remnant frequency of U1_n/U2_n and of the VAF (rad/s).
    interpolation : {"linear", "polar"}
        OLDF's coefficient interpolation (:func:`hoid.multiloop.multiloop_fc`).  Linear
        is the default: on noiseless simulated Paper II data (shipped bentinck2020
        forcing) it gives the smaller OLDF MAE (SI 51 % vs 85 %, DI 24 % vs 27 %;
        docs/reproduction.md).
    maxiter, xatol, fatol, initial_step
        Nelder–Mead settings.
    threads : int
        Threads of the compiled engine (result independent of it).
    engine : {"auto", "batch", "compiled"}
        Engine of the fast implementation (see :func:`hoid.nm.optimizer.multistart_nm`).
    vaf_frequencies : {"all", "forcing"}
        Frequencies of the reported VAF.
    """
    if method not in METHODS:
        raise ParameterError(f"unknown NM method {method!r}; valid: {', '.join(METHODS)}")
    t0 = time.perf_counter()
    model = default_model(data) if model is None else model
    spec = task_spec(model.spec, getattr(data, "preview_time", None), bounds)
    rows = build_rows(method, data, weights=weights, omega_max=omega_max, interpolation=interpolation)
    backend = backend or ("compiled" if implementation == "fast" else "numpy")
    cost = Cost(model, rows, backend)
    if isinstance(x0, Mapping):
        x0 = model.vector(x0)
    ms = multistart_nm(cost, spec.lower, spec.upper, names=spec.names, starts=starts, seed=seed,
                       x0=x0, implementation=implementation, xatol=xatol, fatol=fatol,
                       maxiter=maxiter, initial_step=initial_step, polish=polish, threads=threads,
                       engine=engine)
    theta = ms.x
    vaf = vaf_of(data, model, theta, frequencies=vaf_frequencies, omega_max=omega_max)
    se, dof = curvature_stderr(cost, theta, spec)
    wall = time.perf_counter() - t0
    lims = {n: (lo, hi) for n, lo, hi in zip(spec.names, spec.lower, spec.upper)}
    return IdentificationResult(
        method=method, params=model.mapping(theta), units=dict(zip(spec.names, spec.units)),
        cost=float(ms.fun), vaf=vaf, converged=bool(ms.converged), message=ms.message,
        nfev=ms.nfev, wall_time=wall, data_used=METHODS[method].data_used, seed=seed,
        extra={"implementation": ms.implementation, "backend": backend, "starts": int(ms.x0.shape[0]),
               "n_rows": int(rows.omega.size), "best_start": ms.best_start,
               "starts_converged": int(ms.converged_starts.sum()),
               "f_starts": ms.f_starts.tolist(),
               "optimiser_time": ms.wall_time, "model": repr(model),
               "bounds": {n: [lo, hi] for n, lo, hi in zip(spec.names, spec.lower, spec.upper)},
               "cost_normalisation": "sum W|eps|^2 / sum W|data|^2",
               "polish": bool(polish), "bounds_source": BOUNDS_SOURCE, "stderr_dof": dof,
               **({"interpolation": interpolation} if method == "OLDF" else {})},
        at_bound=at_bound(model.mapping(theta), lims), stderr=se,
        uncertainty_method="gauss-newton" if se else "")


def curvature_stderr(cost: Cost, theta, spec) -> tuple[dict[str, float], int]:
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


def _make(name: str) -> Callable[..., IdentificationResult]:
    def run(data, **options: Any) -> IdentificationResult:
        return identify(name, data, **options)

    run.__name__ = f"identify_{name}"
    run.__doc__ = f"{name}: {METHODS[name].data_used}.  Options: see hoid.nm.methods.identify."
    return run


for _name, _info in METHODS.items():
    register(_name, family="nelder-mead", needs_disturbance=_info.needs_disturbance,
             data_used=_info.data_used, options=keyword_options(identify, skip=("data",)),
             quick_options={"starts": 2, "seed": 0})(_make(_name))
