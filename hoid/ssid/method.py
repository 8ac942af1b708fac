"""The registered identification method ``"SSID"`` (Paper I Sec. III).

``ssid(data, ...)`` identifies the reduced preview (or pursuit) model from the target
closed-loop describing function ``H_cl,t = X/F_t`` at the target frequencies, with the
candidate-pool search of :mod:`hoid.ssid.search`, and returns the suite's one result
type.  Method details and their choices are documented in docs/ssid.md.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal, Mapping

import numpy as np

from hoid.errors import DataError, HoidError, ParameterError, check_option
from hoid.identify.registry import register
from hoid.identify.result import IdentificationResult
from hoid.ssid import pool as _pool
from hoid.models.plants import OPERATOR_PLANT_KINDS
from hoid.ssid.pool import UNITS, CandidatePool
from hoid.ssid.search import search_pool

__all__ = ["ssid", "identify_arrays", "result_from_search"]


def _plant_kind(plant) -> str:
    kind = getattr(plant, "kind", "tf")
    if kind not in OPERATOR_PLANT_KINDS:
        raise ParameterError(f"SSID needs a gain, SI or DI plant (operator equalisation); got "
                             f"plant kind {kind!r}")
    return kind


def result_from_search(res: dict[str, Any], pool: CandidatePool) -> IdentificationResult:
    """Convert the dict of :func:`search_pool` into an :class:`IdentificationResult`."""
    b = res["best"]
    params = {n: float(b[n]) for n in pool.names if n in b}
    if pool.display == "preview":
        params["tau_f"] = float(b["tau_f"])
        params["K_f"] = float(b["alpha"]) * params["T_lf"]        # K_f = α / ω_lf
    else:
        params["K_f"] = float(b["alpha"])
    units = {n: UNITS[n] for n in params}
    extra = {k: v for k, v in res.items() if k not in ("best",)}
    extra["pool"] = pool.describe()
    extra["alpha"] = float(b["alpha"])
    extra["entry"] = int(b["entry"])
    extra["psi_index"] = int(b["psi_index"])
    return IdentificationResult(
        method="SSID", params=params, units=units, cost=float(b["cost"]),
        converged=True, message="global minimum over the stable candidate pool",
        nfev=int(res["stable_entries"]) * int(pool.n_psi), wall_time=float(res["wall_s"]),
        data_used="H_cl,t = X/F_t at omega_t", seed=None, extra=extra)


def identify_arrays(omega, H, plant, *, pool: CandidatePool | None = None,
                    density: int | None = None, display: Literal["preview", "pursuit"] = "preview",
                    phase_margin_deg: float = 0.0, alpha_positive: bool = False,
                    dtype: str = "float64", k_best: int = 10, parallel: bool = True,
                    progress: bool | None = None, client=None, n_partitions: int | None = None,
                    chunk: int | None = None, preview_time: float | None = None,
                    algorithm: str = "bound-first",
                    pool_window: Mapping[str, Mapping[str, Any]] | None = None) -> IdentificationResult:
    """SSID on raw arrays: ``H`` = X/F_t (complex) at ``omega`` (rad/s) for ``plant``.

    See :func:`ssid` for the options.  ``preview_time`` (s) caps the default pool's τ_f
    grid at the preview shown (:mod:`hoid.identify.bounds`; same step count).
    """
    kind = _plant_kind(plant)
    check_option("display", display, ("preview", "pursuit"))
    if pool is None:
        lim = None
        limits = _pool.DEFAULT_LIMITS  # read on first use (data/reference)
        if display == "preview" and preview_time is not None and 0 < preview_time < limits["tau_f"][1]:
            lo = limits["tau_f"][0]
            lim = {"tau_f": (lo if lo < preview_time else 0.0, float(preview_time))}
        pool = (CandidatePool.from_density(kind, density, display=display, limits=lim) if density
                else CandidatePool.from_steps(kind, display=display, limits=lim))
    elif density is not None:
        raise ParameterError("give either pool= or density=, not both")
    if pool.plant_kind != kind:
        raise ParameterError(f"pool is for plant kind {pool.plant_kind!r} but the data's plant "
                             f"is {kind!r}")
    if pool_window and kind in pool_window:  # Paper I Sec. V-B: narrowed limits, same grid
        pool = pool.within(pool_window[kind])
    if not (math.isfinite(phase_margin_deg) and 0 <= phase_margin_deg < 180):
        raise ParameterError(f"phase_margin_deg={phase_margin_deg!r} must be in [0, 180)")
    kw = dict(phase_margin=math.radians(phase_margin_deg), alpha_pos=alpha_positive,
              dtype=dtype, k_best=k_best, algorithm=algorithm)
    if client is not None:
        from hoid.ssid.dask_search import search_pool_dask

        res = search_pool_dask(omega, H, plant, pool, client, n_partitions=n_partitions, **kw)
    else:
        res = search_pool(omega, H, plant, pool, parallel=parallel, progress=progress,
                          chunk=chunk, **kw)
    return result_from_search(res, pool)


@register("SSID", family="ssid", needs_disturbance=False, data_used="H_cl,t = X/F_t at omega_t",
          quick_options={"density": 1}, plant_kinds=OPERATOR_PLANT_KINDS)
def ssid(data, *, pool: CandidatePool | None = None, density: int | None = None,
         display: Literal["preview", "pursuit"] | None = None, phase_margin_deg: float = 0.0,
         alpha_positive: bool = False, dtype: str = "float64", k_best: int = 10,
         parallel: bool = True, progress: bool | None = None, client=None,
         n_partitions: int | None = None, algorithm: str = "bound-first",
         pool_window: Mapping[str, Mapping[str, Any]] | None = None) -> IdentificationResult:
    """Subsystem identification of the preview model (Paper I Sec. III).

    Parameters
    ----------
    data : FrequencyData
        Uses ``H_cl_t`` (X/F_t) at ``omega_t`` and ``plant``.
    pool : CandidatePool, optional
        Candidate pools Φ (feedback grids and T_lf) and Ψ (τ_f).  Default: the full
        Paper II Table III pool, or Paper I Eqs. 20–21 with ``density``; the τ_f grid
        ends at the data's preview time when that is shorter (:mod:`hoid.identify.bounds`).
    density : int, optional
        Paper I d_CP (1..12); 12 is the full pool.
    display : {"preview", "pursuit"}, optional
        Default: "preview" if ``data.preview_time > 0`` else "pursuit" (Ψ collapses,
        H_op = K_f).
    phase_margin_deg : float
        Stability margin: every gain crossover at least this far (deg) from −180°.
    alpha_positive : bool
        Keep only ψ with α > 0 (end of Paper I Sec. III-D).
    dtype : {"float64", "float32"}
        Screening precision; the answer is re-evaluated in float64 either way.
    k_best : int
        Number of best entries reported in ``extra["k_best"]``.
    parallel : bool
        Use all cores (numba prange).
    progress : bool, optional
        Progress bar (default: when stderr is a terminal).
    client : dask.distributed.Client, optional
        Split the pool over the cluster's workers (min-reduce).
    n_partitions : int, optional
        Number of Dask tasks (default: 4 per worker thread).
    algorithm : {"bound-first", "group-bound", "baseline"}
        Pool search (:data:`hoid.ssid.search.ALGORITHMS`; same answer).
    pool_window : mapping plant kind -> {name: (min, max)}, optional
        For data of that plant kind, search only the pool's grid values inside the
        window (:meth:`CandidatePool.within`; e.g. ``{"DI": {"K_e": (0.12, 0.51)}}``,
        Paper I Sec. V-B); other plant kinds are unaffected.

    Returns
    -------
    IdentificationResult
        ``params`` K_e, [T_Le|T_le], tau_v, omega_nms, zeta_nms, K_f, tau_f, T_lf;
        ``cost`` the minimum of Q; ``vaf`` of U (Paper II Eq. 15, as the NM methods
        compute it; NaN without U data); ``extra`` pool size (``entries``), stable entries,
        the time split (``stability_s``, ``cost_s``, ``refine_s``) and ``k_best``.
    """
    try:
        omega, H, plant = data.omega_t, data.H_cl_t, data.plant
    except AttributeError:
        raise DataError(f"SSID needs FrequencyData (omega_t, H_cl_t, plant); got "
                        f"{type(data).__name__}") from None
    if display is None:
        display = "preview" if float(getattr(data, "preview_time", 0.0)) > 0 else "pursuit"
    res = identify_arrays(np.asarray(omega), np.asarray(H), plant, pool=pool, density=density,
                          display=display, phase_margin_deg=phase_margin_deg,
                          alpha_positive=alpha_positive, dtype=dtype, k_best=k_best,
                          parallel=parallel, progress=progress, client=client,
                          n_partitions=n_partitions, preview_time=float(getattr(data, "preview_time", 0.0)),
                          algorithm=algorithm, pool_window=pool_window)
    res = dataclasses.replace(res, vaf=_vaf(data, res, display))
    return _with_uncertainty(data, res, display)


def _with_uncertainty(data, res: IdentificationResult, display: str) -> IdentificationResult:
    """Add the at-bound flags (against the pool's grid limits; K_f is found in closed
    form and has none).  SSID reports no standard errors of its own: its optimum is a
    grid point, not a stationary point of a continuous cost, so a curvature there has no
    statistical meaning.  Its intervals come from run resampling (the jackknife over a
    condition's runs, :mod:`hoid.identify.resampling`), or it has none."""
    from hoid.identify.uncertainty import at_bound

    lims = {k: (float(v[0]), float(v[1])) for k, v in res.extra["pool"]["grids"].items()}
    flags = at_bound(dict(res.params), lims)
    return dataclasses.replace(res, at_bound=flags, stderr={}, uncertainty_method="")


def _vaf(data, res: IdentificationResult, display: str) -> float:
    """VAF of U (Paper II Eq. 15) with the same definition as the Nelder–Mead methods
    (``hoid.frequency.umethod.vaf_of``, all frequencies up to the highest forcing frequency);
    NaN when the data hold no U coefficients."""
    try:
        from hoid.models.operator import PreviewModel
        from hoid.frequency.umethod import vaf_of
    except ImportError:  # pragma: no cover - the NM family is part of the suite
        return float("nan")
    model = PreviewModel(_plant_kind(data.plant), display)
    try:
        return float(vaf_of(data, model, model.vector(dict(res.params))))
    except (HoidError, KeyError, ValueError):
        return float("nan")
