"""The work of one task: simulate a realisation, identify, score (runs on Dask workers).

Pure functions of picklable arguments (a :class:`~hoid.studies.spec.StudySpec` field
subset, a :class:`~hoid.studies.cells.Cell`, a :class:`~hoid.studies.spec.Task`), so
they run unchanged on a LocalCluster or a remote scheduler.

Scores of one fit (Paper II Sec. IV-B6, via :mod:`hoid.metrics`):

* ``mae`` — Eq. 12 over all parameters of the reduced preview model (K_f included).
* ``eps_ol`` — Eq. 13 at the 2N_f forcing frequencies ω_t ∪ ω_d of the forcing set
  (also for single-forcing data: the true subsystems are known everywhere).
* ``eps_cl`` — Eq. 14 at ω_t.
* ``vaf`` — Eq. 15 on the averaged coefficients, ``U_mod = H_ot F_t − H_ox X``, at
  ω_t, ω_d and the remnant frequencies up to the highest forcing frequency of the data
  (the same frequencies for every method of a data kind; ``vaf_method`` is what the
  method itself reports).
* ``verdict``, ``reasons`` — the fit's verdict as the subject analysis gives it
  (:func:`verdict_row`): fold fits, the default estimator's interval
  (``se_<p>``, ``interval_quantile``), validation VAF, thresholds of
  :mod:`hoid.identify.verdict`.

DF spread (Eqs. 10–11): the suite's one definition,
:func:`hoid.frequency.describing.describing_functions` (closed-loop DFs at ω_t and ω_d;
``H_ot``, ``H_ox`` of the multi-loop FC method at the interpolated points of ω_t ∪ ω_d,
the outer, extrapolated points left out; weights ``ρ = 1 − Ŝ_uu,n/S_uu`` per run and
frequency), the same numbers a subject report gives on the same data.
"""

from __future__ import annotations

import json
import time
from functools import lru_cache
from typing import Any

import numpy as np

from hoid.studies.spec import DF_SPREAD, Cell, StudySpec, Task

__all__ = ["simulate_realisation", "run_task", "df_spread_row", "score_fit", "verdict_row",
           "disturbance_input", "remnant_gain"]


@lru_cache(maxsize=4)
def _forcing(name: str):
    from hoid.forcing import load_forcing

    return load_forcing(name)


def _plant(cell: Cell):
    from hoid.models.plants import double_integrator, single_integrator

    return single_integrator(cell.plant_gain) if cell.plant == "SI" else double_integrator(cell.plant_gain)


def _model(cell: Cell):
    from hoid.models.operator import model_for_plant

    return model_for_plant(cell.plant, cell.preview_time)


def simulate_realisation(spec: StudySpec, cell: Cell, realisation: int, kind: str, data_seed: int):
    """One realisation: ``spec.n_targets`` runs (one per target phase set), averaged.

    ``kind`` ``"t"`` simulates the target only, ``"td"`` target and disturbance.
    """
    from hoid.models.remnant import RemnantSpec
    from hoid.simulate import simulate_runs

    fs = _forcing(spec.forcing)
    if spec.n_targets > fs.n_realisations:
        from hoid.errors import ParameterError

        raise ParameterError(f"n_targets={spec.n_targets} but forcing set {spec.forcing!r} has "
                             f"{fs.n_realisations} target realisations")
    model = _model(cell)
    theta = model.vector(cell.params)
    remnant = RemnantSpec(cell.noise_ratio, cell.T_lr) if cell.noise_ratio > 0 else None
    meta = {"study": spec.name, "cell": cell.id, "realisation": int(realisation), "kind": kind,
            "data_seed": int(data_seed), "forcing": spec.forcing,
            "disturbance_scaling": spec.disturbance_scaling, "remnant": spec.remnant}
    t0 = time.perf_counter()
    fd = disturbance_input(spec, cell) if kind == "td" else None
    gain = remnant_gain(spec, cell, kind) if remnant is not None else None
    data = simulate_runs(_plant(cell), model, theta, list(fs.targets[: spec.n_targets]),
                         fd, remnant=remnant, seed=int(data_seed),
                         fs=spec.fs, run_in=spec.run_in, preview_time=cell.preview_time, meta=meta,
                         remnant_gain=gain)
    return data.with_meta(sim_time=time.perf_counter() - t0, remnant_gain=gain)


def disturbance_input(spec: StudySpec, cell: Cell):
    """The disturbance multisine that enters the plant input in ``cell``: the forcing
    set's as it is (``plant_input``) or filtered by the inverse plant
    (``output_equivalent``, :func:`hoid.forcing.plant_input_disturbance`)."""
    from hoid.forcing import plant_input_disturbance

    fd = _forcing(spec.forcing).disturbance
    if fd is None:
        from hoid.errors import ParameterError

        raise ParameterError(f"forcing set {spec.forcing!r} has no disturbance")
    return plant_input_disturbance(fd, _plant(cell)) if spec.disturbance_scaling == "output_equivalent" else fd


def remnant_gain(spec: StudySpec, cell: Cell, kind: str) -> float | None:
    """Fixed remnant gain K_r of ``spec.remnant`` (None: tuned per run to the noise ratio).

    ``fixed_gain``: the gain whose *expected* noise ratio is the cell's, for this data
    kind (:func:`hoid.simulate.expected_remnant_gain`); ``shared_gain``: that of the
    target-only data, for both kinds (the same remnant amplitude with and without the
    disturbance, as for one operator).
    """
    if spec.remnant == "noise_ratio" or cell.noise_ratio <= 0:
        return None
    use = "t" if spec.remnant == "shared_gain" else kind
    # the same for every realisation of a cell: computed once per worker
    return _expected_gain(spec.forcing, spec.disturbance_scaling if use == "td" else "", float(spec.fs),
                          json.dumps(cell.to_dict(), sort_keys=True), use)


@lru_cache(maxsize=32)
def _expected_gain(forcing: str, scaling: str, fs: float, cell_json: str, use: str) -> float:
    from hoid.simulate import expected_remnant_gain

    d = json.loads(cell_json)
    cell = Cell(**d)
    spec = StudySpec("", (), (), 1, forcing=forcing, fs=fs, disturbance_scaling=scaling or "plant_input")
    model = _model(cell)
    fs_ = _forcing(forcing)
    return float(expected_remnant_gain(_plant(cell), model, model.vector(cell.params), fs_.targets[0],
                                       disturbance_input(spec, cell) if use == "td" else None,
                                       noise_ratio=cell.noise_ratio, T_lr=cell.T_lr, fs=fs))


def _base_row(task: Task, spec: StudySpec) -> dict[str, Any]:
    c = task.cell
    return {"key": task.key, "study": task.study, "cell": c.id, "plant": c.plant, "plant_gain": c.plant_gain,
            "noise_ratio": c.noise_ratio, "T_lr": c.T_lr, "method": task.variant.label,
            "method_name": task.variant.method, "data_kind": task.variant.data_kind,
            "realisation": task.realisation, "seed": task.seed, "data_seed": task.data_seed,
            "density": float(task.variant.options.get("density", np.nan)),
            "forcing": spec.forcing, "disturbance_scaling": spec.disturbance_scaling,
            "remnant": spec.remnant, "protocol": spec.protocol}


def score_fit(cell: Cell, data, forcing, params: dict[str, float]) -> dict[str, float]:
    """MAE, ε_OL, ε_CL and VAF of one parameter estimate (see the module docstring); the
    VAF is the suite's one VAF of ``U_mod`` (:func:`hoid.frequency.umethod.vaf_of`)."""
    from hoid.frequency.umethod import vaf_of
    from hoid.metrics import eps_cl, eps_ol, mae
    from hoid.models.loop import closed_loop_target

    model = _model(cell)
    names = model.names
    est = np.array([float(params.get(n, np.nan)) for n in names])
    true = model.vector(cell.params)
    out: dict[str, float] = {}
    out["mae"] = mae(est, true) if np.all(np.isfinite(est)) else float("nan")
    w_t = np.asarray(forcing.targets[0].omega, float)
    w_d = np.asarray(forcing.disturbance.omega, float) if forcing.disturbance is not None else np.zeros(0)
    w2 = np.sort(np.concatenate([w_t, w_d]))
    if np.all(np.isfinite(est)):
        out["eps_ol"] = eps_ol(model.H_ot(w2, est), model.H_ot(w2, true), model.H_ox(w2, est), model.H_ox(w2, true))
        Hce = _plant(cell).freqresp(w_t)
        out["eps_cl"] = eps_cl(closed_loop_target(Hce, model.H_ot(w_t, est), model.H_ox(w_t, est)),
                               closed_loop_target(Hce, model.H_ot(w_t, true), model.H_ox(w_t, true)))
        out["vaf"] = vaf_of(data, model, est, frequencies="all")
    else:
        out.update(eps_ol=float("nan"), eps_cl=float("nan"), vaf=float("nan"))
    return out


def df_spread_row(data, interpolation: str = "linear", normalise: bool = True) -> dict[str, float]:
    """Weighted DF spreads μ_σ (Eq. 11) of H_cl,t, H_cl,d, H_ot and H_ox over the runs:
    the suite's one definition (:mod:`hoid.frequency.describing`), as in a subject report,
    with the study's multi-loop FC interpolation (``StudySpec.interpolation``, ``normalise``)."""
    from hoid.frequency.describing import describing_functions

    s = describing_functions(data, interpolation=interpolation, normalise=normalise).spread
    return {"sigma_cl_t": s["H_cl_t"], "sigma_cl_d": s["H_cl_d"], "sigma_ot": s["H_ot"], "sigma_ox": s["H_ox"]}


def run_task(spec: StudySpec, task: Task, data) -> dict[str, Any]:
    """Run one task on its realisation's data and return its result row.

    Errors of the method are caught and returned as a row with ``status="error"`` (the
    study goes on; a resume retries such tasks).
    """
    from hoid.identify.registry import get_method

    row = _base_row(task, spec)
    t0 = time.perf_counter()
    try:
        if task.variant.method == DF_SPREAD:
            row.update(df_spread_row(data, spec.interpolation, spec.normalise))
            row["wall_time"] = time.perf_counter() - t0
        else:
            method = get_method(task.variant.method)
            opts = dict(task.variant.options)
            if opts.get("weights") == "sml" and task.cell.noise_ratio == 0:
                # noiseless runs have no scatter to weight by; both forms of Eq. 8 have
                # the truth as their minimum there, so the cell is fitted as printed
                opts["weights"] = "uniform"
            if method.accepts("seed"):  # the multi-start NM draws its starts from the task seed
                opts.setdefault("seed", task.seed)
            res = method(data, **opts)
            wall = float(res.wall_time)
            params = {k: float(v) for k, v in res.params.items()}
            row.update({f"p_{k}": v for k, v in params.items()})
            row.update({f"true_{k}": float(v) for k, v in task.cell.params.items()})
            row.update(cost=float(res.cost), vaf_method=float(res.vaf), converged=bool(res.converged),
                       nfev=int(res.nfev), wall_time=wall, message=str(res.message)[:200])
            row.update(score_fit(task.cell, data, _forcing(spec.forcing), params))
            row.update(verdict_row(spec, task, method, data, res, opts))
        row["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - recorded, the study continues
        row.update(status="error", message=f"{type(exc).__name__}: {exc}"[:500],
                   wall_time=time.perf_counter() - t0)
        if task.variant.method != DF_SPREAD:
            row.update(verdict="failed", reasons="error")
    row["task_time"] = time.perf_counter() - t0
    # simulation time of the realisation this task consumed (shared by the tasks of a data kind)
    row["sim_time"] = float(getattr(data, "meta", {}).get("sim_time", np.nan))
    return row


def verdict_row(spec: StudySpec, task: Task, method, data, res, opts) -> dict[str, Any]:
    """The interval and verdict columns of one fit (:func:`hoid.identify.verdict.assess`,
    as the subject analysis gives them, with its default estimator and thresholds).

    ``se_<p>`` are the standard errors of the reported estimator (``uncertainty_method``;
    empty: no interval), ``interval_quantile`` the quantile of its 95 % intervals
    ``p̂ ± q·se``; ``vaf_forcing`` the VAF at ω_t ∪ ω_d the verdict judges,
    ``validation_vaf`` and ``reference_vaf`` the held-out VAFs of the fold fits
    (:attr:`StudySpec.fold_fits`), ``fold_time`` their seconds; ``calibration_key`` the
    method (and OLDF reading) whose measured coverage judged the interval
    (:func:`hoid.identify.calibrated.variant`).
    """
    from hoid.frequency.umethod import vaf_of
    from hoid.identify.verdict import assess

    model = _model(task.cell)
    vaf_f = float(vaf_of(data, model, res.vector(model.names), frequencies="forcing"))
    a = assess(task.variant.method, data, res, opts, vaf=vaf_f, folds=spec.folds_for(method),
               fold_starts=spec.fold_starts)
    r = a.result
    q = float((r.extra or {}).get("interval_quantile", np.nan))
    out: dict[str, Any] = {f"se_{k}": float(v) for k, v in r.stderr.items()}
    out.update(at_bound=",".join(r.at_bound), uncertainty_method=r.uncertainty_method,
               interval_quantile=q, vaf_forcing=vaf_f, validation_vaf=float(a.validation_vaf),
               reference_vaf=float(a.reference_vaf), n_folds=int(a.folds.n) if a.folds is not None else 0,
               fold_time=float(a.fold_time), verdict=a.verdict.verdict, reasons=a.verdict.reason_text,
               calibration_key=((r.extra or {}).get("calibration") or {}).get("key", ""))
    if a.message:
        out["fold_message"] = a.message[:200]
    return out


def warm_up(spec: StudySpec) -> float:
    """Call every method once on exact noiseless data so that JIT compilation (numba)
    is not counted in the computation times of the first tasks; returns seconds spent."""
    from hoid.identify.registry import get_method
    from hoid.simulate import simulate_frequency

    t0 = time.perf_counter()
    fs = _forcing(spec.forcing)
    seen = set()
    for cell in spec.cells:
        for v in spec.variants:
            if (cell.plant, v.method) in seen:
                continue
            seen.add((cell.plant, v.method))
            model = _model(cell)
            data = simulate_frequency(_plant(cell), model, model.vector(cell.params), fs.targets[0],
                                      fs.disturbance if v.data_kind == "td" else None,
                                      preview_time=cell.preview_time)
            method = get_method(v.method)
            opts = dict(v.options, **method.quick_options)
            try:
                method(data, **opts)
            except Exception:  # noqa: BLE001 - the real task will report it
                pass
    return time.perf_counter() - t0
