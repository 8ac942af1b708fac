"""How far each fit of a subject analysis can be trusted: intervals, held-out validation
and the verdict (the analysis side of :mod:`hoid.identify.resampling` and
:mod:`hoid.identify.verdict`).

For every fit with an estimate, the method is refitted once per left-out measurement
run (the fold fits); the folds give the jackknife intervals *and* the validation VAF,
so they are computed once.  The verdict then judges the fit with the thresholds of
:class:`FitCheck` (default :data:`hoid.identify.verdict.DEFAULT_THRESHOLDS`); the
sequence is :func:`hoid.identify.verdict.assess`, the one the simulation studies use.
Per condition, :func:`best_on_held_out` names the method whose good fit the held-out
runs support best (highest validation VAF).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hoid.identify.bootstrap import REPLICATES
from hoid.identify.resampling import ESTIMATORS, FOLD_STARTS
from hoid.identify.verdict import DEFAULT_THRESHOLDS, Thresholds, Verdict, assess, judge

__all__ = ["FitCheck", "check_fit", "best_on_held_out", "add_options", "from_args"]


@dataclass(frozen=True)
class FitCheck:
    """Settings of the fit checks of a subject analysis.

    Attributes
    ----------
    estimator : {"auto", "jackknife", "gauss-newton", "combined", "bootstrap"}
        Which standard errors and intervals are reported (all but the bootstrap are
        always computed; the bootstrap only when it is the one reported).  ``auto``:
        per method the estimator whose 95 % intervals reached their coverage on the
        studies' simulated data (:func:`hoid.identify.calibrated.default_estimator`).
    fold_starts : int
        Starts of a Nelder–Mead fold fit (:data:`hoid.identify.resampling.FOLD_STARTS`).
    folds : bool
        Whether to run the fold fits at all (without them: no jackknife, no validation).
    thresholds : Thresholds
        The verdict's thresholds.
    replicates : int
        Replicates of the bootstrap (:data:`hoid.identify.bootstrap.REPLICATES`).
    """

    estimator: str = "auto"
    fold_starts: int = FOLD_STARTS
    folds: bool = True
    thresholds: Thresholds = field(default_factory=lambda: DEFAULT_THRESHOLDS)
    replicates: int = REPLICATES

    def __post_init__(self) -> None:
        from hoid.errors import ParameterError, check_option

        check_option("uncertainty estimator", self.estimator, ("auto",) + ESTIMATORS)
        if isinstance(self.fold_starts, bool) or int(self.fold_starts) < 1:
            raise ParameterError(f"fold_starts={self.fold_starts!r} must be an integer >= 1")
        if isinstance(self.replicates, bool) or int(self.replicates) < 2:
            raise ParameterError(f"replicates={self.replicates!r} must be an integer >= 2")

    def to_dict(self) -> dict[str, Any]:
        return {"estimator": self.estimator, "fold_starts": int(self.fold_starts), "folds": self.folds,
                "replicates": int(self.replicates), **self.thresholds.to_dict()}


def check_fit(fit, fd_fit, fd_full, options: Mapping[str, Any], check: FitCheck | None = None):
    """Add the fold fits, the reported interval, the validation VAF and the verdict to a
    :class:`analysis.subject.FitResult` (returned changed in place)."""
    check = check or FitCheck()
    if fit.status == "not applicable":
        fit.verdict = Verdict("not applicable")
        return fit
    if fit.result is None:
        fit.verdict = judge(None, vaf=float("nan"), error=fit.message)
        return fit
    a = assess(fit.method, fd_fit, fit.result, options, vaf=fit.vaf_forcing, vaf_data=fd_full,
               estimator=check.estimator, folds=check.folds, fold_starts=check.fold_starts,
               thresholds=check.thresholds, replicates=check.replicates)
    if a.message:
        fit.message = (fit.message + "; " if fit.message else "") + a.message
    fit.result, fit.folds, fit.fold_time, fit.verdict = a.result, a.folds, a.fold_time, a.verdict
    if a.folds is not None:
        fit.validation_vaf, fit.reference_vaf = a.validation_vaf, a.reference_vaf
    return fit


def best_on_held_out(fits: Sequence) -> str:
    """The method whose *good* fit has the highest validation VAF ("" if none)."""
    cand = [(f.validation_vaf, f.method) for f in fits
            if getattr(f, "verdict", None) is not None and f.verdict.good and np.isfinite(f.validation_vaf)]
    return max(cand)[1] if cand else ""


def add_options(p: argparse.ArgumentParser) -> None:
    """The fit-check options of ``analysis subject|batch|demo``."""
    d = DEFAULT_THRESHOLDS
    g = p.add_argument_group("fit checks (verdict, intervals, held-out validation)")
    g.add_argument("--uncertainty", choices=["auto", *ESTIMATORS], default="auto",
                   help="estimator of the reported intervals: jackknife over the runs, gauss-newton "
                        "(curvature), combined, bootstrap (refits on data simulated from the fit with "
                        "the measured remnant), or auto = per method the one whose intervals reached "
                        "their coverage on simulated data (default: %(default)s)")
    g.add_argument("--fold-starts", type=int, default=FOLD_STARTS,
                   help="Nelder-Mead starts of each leave-one-run-out fit (default: %(default)s)")
    g.add_argument("--replicates", type=int, default=REPLICATES,
                   help="bootstrap replicates when the bootstrap is the reported estimator "
                        "(default: %(default)s)")
    g.add_argument("--no-folds", action="store_true",
                   help="skip the leave-one-run-out fits (no jackknife, no validation VAF)")
    g.add_argument("--min-vaf", type=float, default=d.min_vaf,
                   help="lowest VAF [%%] of a good fit (default: %(default)s)")
    g.add_argument("--max-validation-drop", type=float, default=d.max_validation_drop,
                   help="largest drop [percentage points] of the held-out VAF (default: %(default)s)")
    g.add_argument("--max-halfwidth-ratio", type=float, default=d.max_halfwidth_ratio,
                   help="largest interval half-width over |estimate| of a good fit (default: %(default)s)")


def from_args(a: argparse.Namespace) -> FitCheck:
    """The :class:`FitCheck` of parsed command-line options."""
    th = DEFAULT_THRESHOLDS.with_overrides(min_vaf=a.min_vaf, max_validation_drop=a.max_validation_drop,
                                           max_halfwidth_ratio=a.max_halfwidth_ratio)
    return FitCheck(a.uncertainty, int(a.fold_starts), not a.no_folds, th, int(a.replicates))

