"""The Nelder–Mead identification methods (Paper II Table I; App. Table 8.1).

The seven methods CLDF_t, CLDF_td, OLDF, U1_t, U2_td, U1_n and U2_n fit the preview
model to the cost rows of :mod:`hoid.identify.rows` (the table of their data, frequencies
and weights is there) by multi-start Nelder–Mead (:mod:`hoid.nm.optimizer`) on the
compiled cost :class:`hoid.nm.cost.Cost`.  Methods that need the disturbance refuse data
without it.  The model is the reduced prefilter preview model matching the data's plant
and preview time (:func:`hoid.models.operator.model_for_plant`), its bounds Paper II
Table III (``model.spec``) unless ``bounds`` overrides some.

Every method is registered by exact name (``hoid.identify.get_method("U2_td")``) as
``fn(data, **options) -> IdentificationResult``; the options are those of
:func:`identify`.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Literal, Mapping, Sequence

from hoid.errors import DataError, check_option
from hoid.frequency.umethod import vaf_of
from hoid.identify.bounds import BOUNDS_SOURCE, task_spec
from hoid.identify.registry import keyword_options, register
from hoid.identify.result import IdentificationResult
from hoid.identify.rows import METHODS, build_rows
from hoid.identify.uncertainty import at_bound, curvature_stderr
from hoid.models.operator import PreviewModel, model_for_plant
from hoid.models.plants import OPERATOR_PLANT_KINDS
from hoid.nm.cost import Cost
from hoid.nm.optimizer import multistart_nm

__all__ = ["identify", "default_model"]


def default_model(data) -> PreviewModel:
    """Reduced preview model for the data's plant kind and preview time."""
    kind = data.plant.kind
    if kind not in OPERATOR_PLANT_KINDS:
        raise DataError(f"plant kind {kind!r} has no standard operator equalisation; pass model=")
    return model_for_plant(kind, data.preview_time)


def identify(method: str, data, *, starts: int = 100, seed: int | None = 0, weights=None,
             model: PreviewModel | None = None, bounds: Mapping[str, tuple[float, float]] | None = None,
             x0: Sequence[float] | Mapping[str, float] | None = None,
             implementation: Literal["fast", "reference"] = "fast",
             backend: Literal["compiled", "numpy"] | None = None, polish: bool = False,
             omega_max: float | None = None, interpolation: Literal["linear", "polar"] = "linear",
             normalise: bool = True, maxiter: int | None = None, xatol: float = 1e-4, fatol: float = 1e-4,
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
        OLDF's coefficient interpolation (:func:`hoid.frequency.multiloop.multiloop_fc`).  Linear
        is the default: on noiseless simulated Paper II data (shipped bentinck2020
        forcing) it gives the smaller OLDF MAE (SI 51 % vs 85 %, DI 24 % vs 27 %;
        docs/reproduction.md).
    normalise : bool
        OLDF: True (default) interpolates each set's coefficients divided by that set's
        own forcing coefficient (smooth ratios); False the raw coefficients, as Prelim.
        Eqs. 2.1–2.4 print them (:func:`hoid.frequency.multiloop.multiloop_fc`).
    maxiter, xatol, fatol, initial_step
        Nelder–Mead settings.
    threads : int
        Threads of the compiled engine (result independent of it).
    engine : {"auto", "batch", "compiled"}
        Engine of the fast implementation (see :func:`hoid.nm.optimizer.multistart_nm`).
    vaf_frequencies : {"all", "forcing"}
        Frequencies of the reported VAF.
    """
    check_option("NM method", method, METHODS)
    t0 = time.perf_counter()
    model = default_model(data) if model is None else model
    spec = task_spec(model.spec, getattr(data, "preview_time", None), bounds)
    rows = build_rows(method, data, weights=weights, omega_max=omega_max, interpolation=interpolation,
                      normalise=normalise)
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
               "cost_normalisation": ("sum W|eps/sigma|^2 / sum W|data|^2/s_uu" if rows.s_uu is not None
                                      else "sum W|eps|^2 / sum W|data|^2"),
               **({"weights": weights} if isinstance(weights, str) else {}),
               "polish": bool(polish), "bounds_source": BOUNDS_SOURCE, "stderr_dof": dof,
               **({"interpolation": interpolation, "normalise": bool(normalise)} if method == "OLDF" else {})},
        at_bound=at_bound(model.mapping(theta), lims), stderr=se,
        uncertainty_method="gauss-newton" if se else "")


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
