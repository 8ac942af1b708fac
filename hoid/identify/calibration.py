"""How often the intervals of each method cover the truth, on the studies' simulated data.

One *realisation* of a study cell (:func:`hoid.studies.work.simulate_realisation`: one
simulated run per target realisation with remnant, phase-corrected average) is fitted
by each method; the leave-one-run-out refits (:mod:`hoid.identify.resampling`) give the
jackknife interval, the all-runs fit its Gauss–Newton interval, both together the
combined one, and the parametric bootstrap (:mod:`hoid.identify.bootstrap`: refits on
data simulated from the fit with the measured remnant) its own.  For every parameter of
every fit that is not at a bound, an interval *covers* when it contains the cell's
true value.  :func:`summarise` counts them per method × estimator.

A parameter at a bound is left out of the count: there the estimate says more about the
bound than about the operator, and the verdict (:mod:`hoid.identify.verdict`) already
refuses such a fit; coverage is a statement about the fits a reader is shown as usable.

The binomial bound of the test (:func:`binomial_floor`): if a method's intervals cover
with probability ``p`` and the ``n`` counted intervals were independent, the number
covering is Binomial(n, p); the test fails when the count falls below that
distribution's ``alpha`` quantile for ``p`` = the target's lower end (0.90).  The
parameters of one fit are correlated, which widens the real distribution, so ``alpha``
is small (0.001): a failure means the coverage is below 90 % beyond reasonable doubt,
not an unlucky draw.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

__all__ = ["measure_realisation", "summarise", "binomial_floor", "clopper_pearson"]


def measure_realisation(spec, cell, realisation: int, methods: Sequence[str], *,
                        fold_starts: int | None = None,
                        replicates: int | None = None) -> list[dict[str, Any]]:
    """Fit ``methods`` on one realisation of ``cell`` and return one row per
    (method, parameter): truth, estimate, every estimator's standard error and quantile,
    whether each interval covers, and the fit's VAF, validation VAF and reference VAF.
    ``replicates``: bootstrap replicates (default
    :data:`hoid.identify.bootstrap.REPLICATES`; 0 skips the bootstrap)."""
    from hoid.identify.bootstrap import REPLICATES, bootstrap_fits, supports
    from hoid.identify.registry import get_method
    from hoid.errors import ParameterError
    from hoid.identify.resampling import FOLD_STARTS, leave_one_out_fits, quantile, with_uncertainty
    from hoid.identify.uncertainty import at_bound
    from hoid.studies.spec import derive_seed
    from hoid.studies.work import simulate_realisation

    fold_starts = FOLD_STARTS if fold_starts is None else int(fold_starts)
    n_boot = REPLICATES if replicates is None else int(replicates)
    if n_boot == 1 or n_boot < 0:
        raise ParameterError(f"replicates={replicates!r}: 0 (no bootstrap) or an integer >= 2")
    variants = {v.method: v for v in spec.variants}
    data_by_kind: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for name in methods:
        m = get_method(name)
        kind = m.data_kind
        if kind not in data_by_kind:
            seed = derive_seed(spec.seed, cell.id, realisation, "data:" + kind)
            data_by_kind[kind] = simulate_realisation(spec, cell, realisation, kind, seed)
        data = data_by_kind[kind]
        opts = dict(variants[name].options) if name in variants else {}
        if m.accepts("seed"):
            opts.setdefault("seed", derive_seed(spec.seed, cell.id, realisation, "fit:" + name))
        t0 = time.perf_counter()
        res = m(data, **opts)
        t_fit = time.perf_counter() - t0
        folds = leave_one_out_fits(name, data, res, opts, fold_starts=fold_starts)
        t_folds = time.perf_counter() - t0 - t_fit
        boot = (bootstrap_fits(name, data, res, opts, replicates=n_boot, fold_starts=fold_starts,
                               seed=derive_seed(spec.seed, cell.id, realisation, "boot:" + name))
                if n_boot and supports(m) else None)
        t_boot = time.perf_counter() - t0 - t_fit - t_folds
        # every estimator as the analysis computes it (hoid.identify.resampling.with_uncertainty)
        by = with_uncertainty(res, folds, boot=boot).extra["stderr_by"]
        gn, jk, comb, bs = by["gauss-newton"], by["jackknife"], by["combined"], by["bootstrap"]
        q_jk, q_gn = quantile("jackknife", folds.n - 1), quantile("gauss-newton", None)
        q_bs = quantile("bootstrap", boot.n) if boot is not None else float("nan")
        lims = {k: tuple(v) for k, v in (res.extra.get("bounds") or {}).items()}
        flagged = set(at_bound(dict(res.params), lims)) if lims else set(res.at_bound)
        from hoid.frequency.umethod import vaf_of
        from hoid.models.operator import model_for_plant

        model = model_for_plant(cell.plant, cell.preview_time)
        vaf = float(vaf_of(data, model, res.vector(model.names), frequencies="forcing"))
        ok = np.all(np.isfinite(folds.estimates), axis=1)
        fold_mean = dict(zip(folds.names, np.nanmean(folds.estimates[ok], axis=0))) if ok.any() else {}
        for p, est in res.params.items():
            true = float(cell.params[p]) if p in cell.params else float("nan")
            row = {"cell": cell.id, "plant": cell.plant, "noise_ratio": cell.noise_ratio,
                   "realisation": int(realisation), "method": name, "param": p,
                   "true": true, "estimate": float(est),
                   "fold_mean": float(fold_mean.get(p, np.nan)), "at_bound": p in flagged,
                   "n_runs": int(data.n_runs), "n_folds": folds.n,
                   "vaf": vaf, "validation_vaf": folds.validation, "reference_vaf": folds.reference,
                   "converged": bool(res.converged), "fit_s": t_fit, "folds_s": t_folds,
                   "bootstrap_s": t_boot, "replicates": boot.n if boot is not None else 0,
                   "starts": int(res.extra.get("starts", 0) or 0), "fold_starts": fold_starts}
            for tag, se, q in (("gauss-newton", gn, q_gn), ("jackknife", jk, q_jk),
                               ("combined", comb, q_jk), ("bootstrap", bs, q_bs)):
                s = float(se.get(p, np.nan))
                row[f"se_{tag}"] = s
                row[f"q_{tag}"] = q
                # an infinite interval covers (the verdict calls the parameter unidentified)
                row[f"covered_{tag}"] = bool(s == np.inf or (np.isfinite(s) and abs(float(est) - true) <= q * s))
            rows.append(row)
    return rows


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial confidence interval of a proportion ``k/n``."""
    from scipy import stats

    a = 1 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def binomial_floor(n: int, p: float = 0.90, alpha: float = 0.001) -> int:
    """Smallest count of covering intervals out of ``n`` that is not below the
    ``alpha`` quantile of Binomial(n, p) (see the module docstring)."""
    from scipy import stats

    return int(stats.binom.ppf(alpha, int(n), float(p)))


def summarise(rows) -> "Any":
    """Coverage per method × estimator over the parameters not at a bound (a DataFrame:
    intervals counted, covering, coverage, its 95 % Clopper–Pearson interval, fits)."""
    import pandas as pd

    df = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    use = df[~df["at_bound"].astype(bool)]
    out = []
    for (method,), g in use.groupby(["method"], sort=False):
        for est in ("gauss-newton", "jackknife", "combined", "bootstrap"):
            if f"se_{est}" not in g:
                continue
            have = g[np.isfinite(g[f"se_{est}"]) | (g[f"se_{est}"] == np.inf)]
            n, k = int(len(have)), int(have[f"covered_{est}"].sum())
            lo, hi = clopper_pearson(k, n) if n else (np.nan, np.nan)
            out.append({"method": method, "estimator": est, "intervals": n, "covering": k,
                        "coverage": k / n if n else np.nan, "ci_low": lo, "ci_high": hi,
                        "fits": int(df[df["method"] == method][["cell", "realisation"]]
                                    .drop_duplicates().shape[0]),
                        "at_bound_left_out": int((df[df["method"] == method]["at_bound"]).sum())})
    return pd.DataFrame(out)
