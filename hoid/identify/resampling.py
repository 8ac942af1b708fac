"""Leave-one-run-out refits of a condition: jackknife intervals and held-out validation.

One set of refits serves two purposes.  For each measurement run ``i`` of a condition
the method is fitted again on the average of the other runs (:func:`leave_one_out`);

* the spread of these fold estimates gives the **jackknife** standard error

      se_j = √((n − 1)/n · Σ_i (θ̂_(i) − θ̄_(·))²),

  and the 95 % interval ``θ̂ ± t_{n−1, 0.975}·se_j`` (Student's t with n − 1 degrees of
  freedom: with the 3–5 runs of a condition the normal quantile 1.96 would be far too
  narrow; the t quantile is the standard small-sample choice for a jackknife);
* the fold fit is scored on the run it did not see (:func:`held_out`): the
  **validation VAF** (Paper II Eq. 15 at the forcing frequencies ω_t ∪ ω_d, the
  frequencies of the reported fit VAF) of run ``i`` under the fold-``i`` model.  Its
  reference is the VAF of the all-runs fit on the same single runs (a single run holds
  n times the remnant power of the n-run average, so a drop against the average's fit
  VAF would mostly measure noise); ``validation_drop`` in :mod:`hoid.identify.verdict`
  compares the two.

Cost.  The fold fits of a Nelder–Mead method start from the all-runs estimate plus
``FOLD_STARTS − 1`` random starts (seeded), instead of the method's 100 random starts:
the jackknife asks how the optimum *moves* when one run is left out, so the fold search
is a local one around the known optimum, with a few random starts to catch a fold whose
data prefer another basin.  With 5 runs this adds 5 × 5 = 25 starts to the 100 of the fit.  Methods without explicit starts (SSID) run with their own options.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hoid.errors import DataError

__all__ = ["FOLD_STARTS", "LEVEL", "ESTIMATORS", "Folds", "leave_one_out", "held_out",
           "fold_options", "leave_one_out_fits", "jackknife_spread", "jackknife_stderr", "quantile",
           "intervals", "response_band", "with_uncertainty", "min_runs", "grid_variance"]

#: Starts of a Nelder–Mead fold fit: the all-runs estimate plus this many minus one random.
FOLD_STARTS = 5
#: Nominal coverage of the reported intervals.
LEVEL = 0.95
#: The uncertainty estimators: from the data's own scatter over runs, from the curvature
#: of the cost, both together (see :func:`with_uncertainty`), or from refits on data
#: simulated from the fit with the measured remnant (:mod:`hoid.identify.bootstrap`).
ESTIMATORS: tuple[str, ...] = ("jackknife", "gauss-newton", "combined", "bootstrap")


def min_runs() -> int:
    """Fewest runs for a jackknife: 3 (two degrees of freedom for the t quantile)."""
    return 3


def leave_one_out(data, i: int):
    """The condition average of ``data``'s runs without run ``i`` (a FrequencyData).

    ``data.per_run`` holds the phase-corrected coefficients of every run, so the
    leave-one-out average is their mean over the other runs.
    """
    _need_runs(data, 2)
    keep = np.arange(data.n_runs) != int(i)
    per = {s: {sig: v[keep] for sig, v in d.items()} for s, d in data.per_run.items()}
    coefs = {s: {sig: v.mean(axis=0) for sig, v in d.items()} for s, d in per.items()}
    return dataclasses.replace(data, coefs=coefs, n_runs=data.n_runs - 1, per_run=per)


def held_out(data, i: int):
    """Run ``i`` of ``data`` alone (its phase-corrected coefficients, one run)."""
    _need_runs(data, 2)
    coefs = {s: {sig: v[int(i)] for sig, v in d.items()} for s, d in data.per_run.items()}
    return dataclasses.replace(data, coefs=coefs, n_runs=1, per_run=None)


def _need_runs(data, n: int) -> None:
    data.need_runs(n, "leave-one-run-out")


@dataclass(frozen=True)
class Folds:
    """The leave-one-run-out refits of one method on one condition.

    Attributes
    ----------
    method : str
    names : tuple of str
        Parameter names (columns of ``estimates``).
    estimates : ndarray (n_runs, n_par)
        Fold estimates; a row of NaN where the fold fit failed.
    validation_vaf : ndarray (n_runs,)
        VAF (%) of held-out run i under the fold-i model, forcing frequencies.
    reference_vaf : ndarray (n_runs,)
        VAF (%) of the all-runs fit on the same run i.
    errors : tuple of str
        ``""`` per fold, or why its fit failed.
    options : mapping
        The options the fold fits ran with (without the start matrix).
    """

    method: str
    names: tuple[str, ...]
    estimates: np.ndarray
    validation_vaf: np.ndarray
    reference_vaf: np.ndarray
    errors: tuple[str, ...]
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Folds whose fit succeeded."""
        return int(np.sum(np.all(np.isfinite(self.estimates), axis=1)))

    @property
    def validation(self) -> float:
        """Mean validation VAF over the folds, % (NaN without folds)."""
        v = self.validation_vaf[np.isfinite(self.validation_vaf)]
        return float(np.mean(v)) if v.size else float("nan")

    @property
    def reference(self) -> float:
        """Mean VAF of the all-runs fit on the single runs, %."""
        v = self.reference_vaf[np.isfinite(self.reference_vaf)]
        return float(np.mean(v)) if v.size else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "names": list(self.names),
                "estimates": [dict(zip(self.names, map(float, r))) for r in self.estimates],
                "validation_vaf": self.validation_vaf.tolist(), "reference_vaf": self.reference_vaf.tolist(),
                "errors": list(self.errors), "options": {k: v for k, v in self.options.items()
                                                        if isinstance(v, (int, float, str, bool))}}


def fold_options(method, result, options: Mapping[str, Any], *, fold_starts: int = FOLD_STARTS,
                 seed: int = 0) -> dict[str, Any]:
    """Options of the fold fits (see the module docstring): NM methods start at the
    all-runs estimate plus ``fold_starts − 1`` seeded random starts inside the bounds."""
    opts = dict(options)
    if not (method.accepts("x0") and method.accepts("bounds")):
        return opts
    bounds = (result.extra or {}).get("bounds") or {}
    names = list(result.params)
    if not bounds or any(n not in bounds for n in names):
        return opts
    lo = np.array([bounds[n][0] for n in names], float)
    hi = np.array([bounds[n][1] for n in names], float)
    inset = 1e-6 * (hi - lo)  # a start exactly on a bound is outside the open sine map
    best = np.clip(result.vector(names), lo + inset, hi - inset)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x464F4C44])  # "FOLD"
    rand = lo + inset + rng.random((max(int(fold_starts), 1) - 1, len(names))) * (hi - lo - 2 * inset)
    opts["x0"] = np.vstack([best[None, :], rand])
    opts.pop("starts", None)
    return opts


def _model_of(data, options: Mapping[str, Any]):
    from hoid.models.operator import model_for_plant

    m = options.get("model")
    return m if m is not None else model_for_plant(data.plant.kind, data.preview_time)


def _vaf(data, model, params: Mapping[str, float]) -> float:
    from hoid.frequency.umethod import vaf_of

    try:
        return float(vaf_of(data, model, model.vector({k: float(v) for k, v in params.items()}),
                            frequencies="forcing"))
    except (ValueError, KeyError, DataError):
        return float("nan")


def leave_one_out_fits(method: str, data, result, options: Mapping[str, Any] | None = None, *,
                       vaf_data=None, fold_starts: int = FOLD_STARTS) -> Folds:
    """Refit ``method`` once per left-out run and score each fold on its held-out run.

    Parameters
    ----------
    method : str
        Registered method name.
    data : FrequencyData
        The data the all-runs fit used (with per-run coefficients of >= 2 runs).
    result : IdentificationResult
        The all-runs fit (its estimate seeds the NM fold fits).
    options : mapping
        The all-runs fit's options.
    vaf_data : FrequencyData, optional
        Data whose single runs are scored (default ``data``); the analysis fits on a
        remnant-limited copy and scores on the full data.
    fold_starts : int
        Starts of an NM fold fit (:data:`FOLD_STARTS`).
    """
    from hoid.identify.registry import get_method

    m = get_method(method)
    _need_runs(data, 2)
    vaf_data = data if vaf_data is None else vaf_data
    options = dict(options or {})
    seed = options.get("seed")
    fopts = fold_options(m, result, options, fold_starts=fold_starts, seed=0 if seed is None else int(seed))
    model = _model_of(data, options)
    names = tuple(result.params)
    n = data.n_runs
    est = np.full((n, len(names)), np.nan)
    val, ref = np.full(n, np.nan), np.full(n, np.nan)
    errors = []
    for i in range(n):
        single = held_out(vaf_data, i)
        ref[i] = _vaf(single, model, result.params)
        try:
            r = m(leave_one_out(data, i), **fopts)
        except Exception as exc:  # noqa: BLE001 - one failed fold is recorded, not fatal
            errors.append(f"{type(exc).__name__}: {exc}")
            continue
        errors.append("")
        est[i] = [float(r.params.get(k, np.nan)) for k in names]
        val[i] = _vaf(single, model, r.params)
    shown = {k: v for k, v in fopts.items() if k != "x0"}
    if "x0" in fopts:
        shown["fold_starts"] = int(len(fopts["x0"]))
    return Folds(method, names, est, val, ref, tuple(errors), shown)


def jackknife_spread(samples) -> np.ndarray:
    """``√((n − 1)/n · Σ_i (x_i − x̄)²)`` over the first axis of ``samples`` (the fold
    values of any quantity: parameters, a model's log-magnitude or phase per frequency)."""
    x = np.asarray(samples, dtype=float)
    n = x.shape[0]
    return np.sqrt((n - 1) / n * np.sum((x - x.mean(axis=0)) ** 2, axis=0))


def jackknife_stderr(folds: Folds) -> dict[str, float]:
    """Jackknife standard errors from the fold estimates (module docstring); empty with
    fewer than :func:`min_runs` successful folds."""
    ok = np.all(np.isfinite(folds.estimates), axis=1)
    if int(ok.sum()) < min_runs():
        return {}
    return {k: float(v) for k, v in zip(folds.names, jackknife_spread(folds.estimates[ok]))}


def response_band(folds: Folds, response, centre: np.ndarray, q: float):
    """The jackknife band of a model response over frequency.

    ``response(params: mapping) -> complex array`` evaluates the response of one
    parameter set; ``centre`` is that of the all-runs fit.  The jackknife spread of
    ``log|H|`` and of the phase about the centre (degrees) at each frequency, times the
    interval quantile ``q``, gives ``(mag_low, mag_high, phase_low_offset,
    phase_high_offset)``; None with fewer than :func:`min_runs` folds.
    """
    ok = np.all(np.isfinite(folds.estimates), axis=1)
    if int(ok.sum()) < min_runs():
        return None
    H = np.stack([np.asarray(response(dict(zip(folds.names, row))), complex) for row in folds.estimates[ok]])
    centre = np.asarray(centre, complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        dlog = np.log(np.abs(H) / np.abs(centre))
        dph = np.degrees(np.angle(H / centre))
    s_mag, s_ph = jackknife_spread(dlog), jackknife_spread(dph)
    mag = np.abs(centre)
    return mag * np.exp(-q * s_mag), mag * np.exp(q * s_mag), -q * s_ph, q * s_ph


def grid_variance(low: float, high: float, n: int) -> float:
    """Variance of the rounding error of an estimate restricted to a grid of ``n`` points
    over [low, high] (SSID's candidate pool): uniform over ± half a step, ``Δ²/12``.
    The folds of a grid method often land on the same grid point, so their spread alone
    would claim a precision finer than the grid."""
    step = (high - low) / (n - 1)
    return step * step / 12.0


def quantile(estimator: str, dof: int | None, level: float = LEVEL) -> float:
    """Two-sided quantile of an interval: Student's t with ``dof`` degrees of freedom
    for the jackknife (n − 1) and the bootstrap (B replicates), the normal one for the
    curvature estimate (its residual degrees of freedom are in the hundreds)."""
    from scipy import stats

    p = 0.5 + level / 2
    if estimator in ("jackknife", "combined", "bootstrap"):
        return float(stats.t.ppf(p, max(int(dof or 1), 1)))
    return float(stats.norm.ppf(p))


def intervals(params: Mapping[str, float], stderr: Mapping[str, float], q: float) -> dict[str, tuple[float, float]]:
    """``θ̂ ± q·se`` per parameter with a finite or infinite standard error."""
    out = {}
    for k, v in params.items():
        se = stderr.get(k)
        if se is None or not np.isfinite(float(v)):
            continue
        out[k] = (float(v) - q * float(se), float(v) + q * float(se))
    return out


def with_uncertainty(result, folds: Folds | None, *, estimator: str = "jackknife",
                     level: float = LEVEL, boot=None):
    """``result`` with ``stderr`` from ``estimator`` and every estimator kept in ``extra``.

    ``"combined"`` is ``√(se_gn² + se_jk²)`` with the jackknife's t quantile: the run
    scatter cannot see an error the runs share (the remnant in the measured X that the U
    and OLDF costs take as exact, an interpolation error), the curvature's residual
    variance includes such misfit but assumes white residuals; their sum is the
    conservative choice for the methods whose intervals under-cover with either alone
    (docs/identification.md, "Interval coverage").

    ``"bootstrap"`` is the root-mean-square distance of the refits ``boot``
    (:class:`hoid.identify.bootstrap.Replicates`) from the estimate, with the t quantile
    of B degrees of freedom.

    ``extra["stderr_by"]`` maps each estimator to its standard errors, ``extra["interval"]``
    holds the reported ``level`` interval per parameter and ``extra["interval_quantile"]``
    its quantile.  Where the asked estimator has no value (a jackknife with fewer than
    three runs; SSID, which has no curvature estimate), ``stderr`` is empty and the fit
    has no interval; ``uncertainty_method`` says which estimator the numbers are.
    """
    if estimator not in ESTIMATORS:
        from hoid.errors import ParameterError

        raise ParameterError(f"uncertainty estimator {estimator!r}; choose one of {', '.join(ESTIMATORS)}")
    extra = dict(result.extra)
    gn = dict(extra.get("stderr_by", {}).get("gauss-newton", {})) or (
        dict(result.stderr) if result.uncertainty_method == "gauss-newton" else {})
    jk = jackknife_stderr(folds) if folds is not None else {}
    grids = ((extra.get("pool") or {}).get("grids") or {}) if jk else {}
    for k, g in grids.items():  # a grid estimate: add its rounding error (see grid_variance)
        if k in jk and int(g[2]) > 1:
            jk[k] = float(np.sqrt(jk[k] ** 2 + grid_variance(float(g[0]), float(g[1]), int(g[2]))))
    comb = {k: float(np.hypot(gn[k], jk[k])) for k in jk if k in gn} if jk and gn else {}
    bs = boot.stderr() if boot is not None else {}
    extra["stderr_by"] = {"gauss-newton": gn, "jackknife": jk, "combined": comb, "bootstrap": bs}
    se = extra["stderr_by"][estimator]
    dof = boot.n if estimator == "bootstrap" and boot is not None else (
        (folds.n - 1) if folds is not None else None)
    q = quantile(estimator, dof, level)
    extra["interval_quantile"] = q if se else float("nan")
    extra["interval_level"] = level
    # a parameter on a bound has no interval: there the estimate and its spread say more
    # about the bound than about the operator
    extra["interval"] = {k: list(v) for k, v in intervals(result.params, se, q).items()
                         if k not in result.at_bound}
    if folds is not None:
        extra["folds"] = folds.to_dict()
    if boot is not None:
        extra["bootstrap"] = boot.to_dict()
    return dataclasses.replace(result, stderr=dict(se), uncertainty_method=estimator if se else "",
                               extra=extra)


def fold_table(folds: Sequence[Folds]) -> list[dict[str, Any]]:
    """One row per (method, fold): fold estimates and validation VAFs (for reports)."""
    rows = []
    for f in folds:
        for i in range(f.estimates.shape[0]):
            rows.append({"method": f.method, "fold": i, "validation_vaf": float(f.validation_vaf[i]),
                         "reference_vaf": float(f.reference_vaf[i]), "error": f.errors[i] if i < len(f.errors) else "",
                         **{f"p_{k}": float(v) for k, v in zip(f.names, f.estimates[i])}})
    return rows
