"""A verdict on every fit: ``good``, ``doubtful`` or ``failed``, with its reasons.

The thresholds live here and nowhere else (:class:`Thresholds`; the command lines
override them with ``--min-vaf``, ``--max-validation-drop``, ``--max-halfwidth-ratio``).

Reasons (a fit with any of them is not ``good``)
------------------------------------------------
``failed``

* ``error`` — the method raised; there is no estimate.
* ``non_finite`` — an estimate or the cost is NaN or infinite.
* ``negative_vaf`` — VAF < 0 %: the model's control output is further from the measured
  one than no model at all (U_mod = 0); its parameters describe nothing.

``doubtful``

* ``at_bound:<p>`` — parameter ``p`` lies on, or within 1 % of the range from, a bound
  of the search space (:data:`hoid.identify.uncertainty.AT_BOUND_FRACTION`): the
  estimate then says more about the bound than about the operator, and its interval is
  no confidence statement.
* ``unidentified:<p>`` — the reported interval of ``p`` is wider than the estimate:
  its half-width ``q·se`` exceeds ``max_halfwidth_ratio·|θ̂|`` (default 1: the 95 %
  interval reaches past zero, so the data do not even fix the sign or the presence of
  the term), or its standard error is infinite (a direction the data do not determine).
* ``no_interval`` — no interval could be computed (a jackknife needs the per-run data of
  >= 3 runs; SSID has no curvature interval), so whether the parameters are determined
  is unknown.
* ``low_vaf`` — VAF (Paper II Eq. 15 at ω_t ∪ ω_d) below ``min_vaf`` = 60 %.  Paper II
  Sec. V-B3 reports experiment VAFs of about 95 % (SI) and 60–80 % (DI) for every method
  and Sec. VI names 70 % as the lowest VAF of the best single-forcing method; below the
  lower end of what every method reached on the thesis' own subjects, the model misses
  so much of the control output that its parameters are not a description of it.
* ``validation_drop`` — the validation VAF (fit on all runs but one, scored on the one
  left out; :mod:`hoid.identify.resampling`) is more than ``max_validation_drop`` = 10
  percentage points below the VAF of the all-runs fit on the same single runs: the fit
  follows the particular runs' noise rather than the operator.  On the studies'
  simulated data (true model structure, NR 0.25–0.75) the drop of the U methods stays
  below 5 points in 99 % of fits; it exceeds 10 points in 3 % of CLDF_t and 4 % of OLDF
  fits and in 29 % of CLDF_td fits, nearly all on DI, where CLDF_td's fits fail in other
  ways too (docs/identification.md, "The verdict").
* ``optimiser`` — the Nelder–Mead search reported no convergence of its best start.
* ``uncalibrated_interval`` — the method's reported intervals covered the truth in fewer
  than 90 % of the simulated fits where they claim 95 % (:mod:`hoid.identify.calibrated`,
  docs/identification.md): its parameters are less sure than any interval it can show.

:func:`assess` is the one sequence that gives a fit its interval and verdict (fold fits,
the reported estimator, :func:`judge`); the subject analysis
(:mod:`analysis.fitcheck`) and the simulation studies (:mod:`hoid.studies.work`) both
call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

__all__ = ["Thresholds", "Verdict", "DEFAULT_THRESHOLDS", "VERDICTS", "judge", "not_applicable",
           "Assessment", "assess", "verdict_columns"]

#: The verdicts, best first.
VERDICTS: tuple[str, ...] = ("good", "doubtful", "failed")


@dataclass(frozen=True)
class Thresholds:
    """Limits of a ``good`` fit (see the module docstring for their reasoning).

    Attributes
    ----------
    min_vaf : float
        Lowest VAF (%, forcing frequencies) of a good fit.
    max_validation_drop : float
        Largest drop (percentage points) of the validation VAF below the all-runs
        fit's VAF on the same held-out runs.
    max_halfwidth_ratio : float
        Largest ratio of an interval's half-width to the estimate's magnitude.
    """

    min_vaf: float = 60.0
    max_validation_drop: float = 10.0
    max_halfwidth_ratio: float = 1.0

    def __post_init__(self) -> None:
        from hoid.errors import ParameterError

        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ParameterError(f"verdict threshold {f.name}={v!r} must be a finite number")
        if not self.max_validation_drop >= 0 or not self.max_halfwidth_ratio > 0:
            raise ParameterError(f"verdict thresholds: max_validation_drop must be >= 0 and "
                                 f"max_halfwidth_ratio > 0 (got {self.max_validation_drop!r}, "
                                 f"{self.max_halfwidth_ratio!r})")
        if not self.min_vaf <= 100:
            raise ParameterError(f"verdict threshold min_vaf={self.min_vaf!r} % must be <= 100")

    def with_overrides(self, **values: float | None) -> "Thresholds":
        """A copy with the given (not None) values replaced."""
        return replace(self, **{k: float(v) for k, v in values.items() if v is not None})

    def to_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


DEFAULT_THRESHOLDS = Thresholds()


@dataclass(frozen=True)
class Verdict:
    """A fit's verdict and the reasons for it."""

    verdict: str
    reasons: tuple[str, ...] = ()

    @property
    def good(self) -> bool:
        return self.verdict == "good"

    @property
    def text(self) -> str:
        """``"good"``, or e.g. ``"doubtful: at_bound:tau_f, low_vaf"``."""
        return self.verdict + (f": {', '.join(self.reasons)}" if self.reasons else "")

    @property
    def reason_text(self) -> str:
        return ",".join(self.reasons)


def not_applicable() -> Verdict:
    """The verdict of a method that could not run on the data (no fit to judge)."""
    return Verdict("not applicable")


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def judge(result, *, vaf: float, validation_vaf: float = float("nan"),
          reference_vaf: float = float("nan"), thresholds: Thresholds = DEFAULT_THRESHOLDS,
          error: str = "", interval_calibrated: bool | None = None) -> Verdict:
    """The verdict on one fit.

    Parameters
    ----------
    result : IdentificationResult or None
        The fit (None when the method raised: ``error`` says why).
    vaf : float
        The fit's VAF, % (forcing frequencies).
    validation_vaf, reference_vaf : float
        Mean held-out VAF of the fold fits and mean VAF of the all-runs fit on the same
        single runs, % (NaN without folds: no ``validation_drop`` check).
    thresholds : Thresholds
    error : str
        The method's error message when it raised.
    interval_calibrated : bool or None
        Whether the reported estimator's intervals reach their coverage for this method
        (:func:`hoid.identify.calibrated.calibrated`; None: not measured).
    """
    if result is None:
        return Verdict("failed", ("error",))
    failed: list[str] = []
    if not all(_finite(v) for v in result.params.values()) or not _finite(result.cost):
        failed.append("non_finite")
    if _finite(vaf) and float(vaf) < 0:
        failed.append("negative_vaf")
    if failed:
        return Verdict("failed", tuple(failed))
    reasons = [f"at_bound:{p}" for p in result.at_bound]
    q = float((result.extra or {}).get("interval_quantile", float("nan")))
    if not result.stderr:
        reasons.append("no_interval")
    else:
        for p, v in result.params.items():
            if p in result.at_bound or p not in result.stderr:
                continue
            se = float(result.stderr[p])
            half = q * se if _finite(q) else se
            if not math.isfinite(se) or half > thresholds.max_halfwidth_ratio * abs(float(v)):
                reasons.append(f"unidentified:{p}")
    if _finite(vaf) and float(vaf) < thresholds.min_vaf:
        reasons.append("low_vaf")
    if _finite(validation_vaf) and _finite(reference_vaf) and \
            float(reference_vaf) - float(validation_vaf) > thresholds.max_validation_drop:
        reasons.append("validation_drop")
    if not bool(result.converged):
        reasons.append("optimiser")
    if interval_calibrated is False and result.stderr:
        reasons.append("uncalibrated_interval")
    return Verdict("doubtful" if reasons else "good", tuple(reasons))


def verdict_columns(v: Verdict) -> Mapping[str, str]:
    """The table columns of a verdict: ``verdict`` and ``reasons`` (comma-separated)."""
    return {"verdict": v.verdict, "reasons": v.reason_text}


@dataclass(frozen=True)
class Assessment:
    """What :func:`assess` found about one fit.

    Attributes
    ----------
    result : IdentificationResult or None
        The fit with the reported interval (``stderr``, ``uncertainty_method``,
        ``extra["interval"]``, ``extra["interval_quantile"]``); None when the method raised.
    verdict : Verdict
    folds : Folds or None
        The leave-one-run-out refits (None when they were not run or failed).
    estimator : str
        The estimator asked for (``uncertainty_method`` of ``result`` is empty when it
        had no value).
    validation_vaf, reference_vaf : float
        Mean held-out VAF of the folds and of the all-runs fit on the same runs, % (NaN
        without folds).
    fold_time : float
        Seconds spent in the fold fits.
    message : str
        Why the fold fits failed ("" when they ran or were not asked for).
    """

    result: Any
    verdict: Verdict
    folds: Any = None
    estimator: str = ""
    validation_vaf: float = float("nan")
    reference_vaf: float = float("nan")
    fold_time: float = 0.0
    message: str = ""


def assess(method: str, data, result, options: Mapping[str, Any] | None = None, *, vaf: float,
           vaf_data=None, estimator: str = "auto", folds: bool = True, fold_starts: int | None = None,
           thresholds: Thresholds = DEFAULT_THRESHOLDS, error: str = "",
           replicates: int | None = None) -> Assessment:
    """The interval and verdict of one fit of ``method`` on ``data``.

    With ``folds`` (and per-run data of at least
    :func:`hoid.identify.resampling.min_runs` runs) the method is refitted once per
    left-out run (:func:`hoid.identify.resampling.leave_one_out_fits`, which gives the
    jackknife and the validation VAF); the reported standard errors are those of
    ``estimator`` (``"auto"``: :func:`hoid.identify.calibrated.default_estimator` for
    the method, its OLDF reading and the data's plant), and
    :func:`judge` gives the verdict, with whether that estimator reached its coverage
    (:func:`hoid.identify.calibrated.calibrated`).  When that estimator is
    ``"bootstrap"``, the fit is also refitted on ``replicates`` data sets simulated from
    it (:func:`hoid.identify.bootstrap.bootstrap_fits`; Nelder–Mead methods only).

    Parameters
    ----------
    method : str
        Registered method name.
    data : FrequencyData
        The data the fit used.
    result : IdentificationResult or None
        The fit (None when the method raised; ``error`` says why).
    options : mapping
        The fit's options (the fold fits reuse them; NM folds start at the estimate).
    vaf : float
        The fit's VAF at the forcing frequencies, %.
    vaf_data : FrequencyData, optional
        Data whose single runs the folds are scored on (default ``data``).
    fold_starts : int, optional
        Starts of an NM fold fit (default :data:`hoid.identify.resampling.FOLD_STARTS`);
        a bootstrap refit starts the same way.
    replicates : int, optional
        Bootstrap replicates (default :data:`hoid.identify.bootstrap.REPLICATES`).
    """
    import time

    from hoid.identify.bootstrap import REPLICATES, bootstrap_fits, supports
    from hoid.identify.calibrated import calibrated, coverage, default_estimator, variant
    from hoid.identify.registry import get_method
    from hoid.identify.resampling import FOLD_STARTS, leave_one_out_fits, min_runs, with_uncertainty

    if result is None:
        return Assessment(None, judge(None, vaf=float("nan"), error=error))
    fo = None
    message = ""
    t0 = time.perf_counter()
    per_run = getattr(data, "per_run", None)
    if folds and per_run is not None and data.n_runs >= min_runs():
        try:
            fo = leave_one_out_fits(method, data, result, options or {}, vaf_data=vaf_data,
                                    fold_starts=FOLD_STARTS if fold_starts is None else int(fold_starts))
        except Exception as exc:  # noqa: BLE001 - the fit stays, without folds
            message = f"fold fits failed: {exc}"
    key = variant(method, result.extra)  # OLDF's readings are calibrated one by one
    plant = getattr(getattr(data, "plant", None), "kind", None)  # and each plant on its own
    est = default_estimator(key, plant) if estimator == "auto" else estimator
    boot = None
    if est == "bootstrap" and per_run is not None and data.n_runs >= 2 and supports(get_method(method)):
        try:
            boot = bootstrap_fits(method, data, result, options or {},
                                  replicates=REPLICATES if replicates is None else int(replicates),
                                  fold_starts=fold_starts)
        except Exception as exc:  # noqa: BLE001 - the fit stays, without a bootstrap interval
            message = (message + "; " if message else "") + f"bootstrap failed: {exc}"
    fold_time = time.perf_counter() - t0
    res = with_uncertainty(result, fo, estimator=est, boot=boot)
    res = replace(res, extra={**res.extra, "calibration": {
        "key": key, "plant": plant, "estimator": est, "coverage": coverage(key, est, plant)}})
    val, ref = (fo.validation, fo.reference) if fo is not None else (float("nan"), float("nan"))
    v = judge(res, vaf=vaf, validation_vaf=val, reference_vaf=ref, thresholds=thresholds,
              interval_calibrated=calibrated(key, est, plant))
    return Assessment(res, v, fo, est, val, ref, fold_time, message)
