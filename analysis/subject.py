"""Subject-level analysis: per condition the averaged frequency data, DFs, remnant,
crossover and the fits of every registered identification method; tables out.

Entry points
------------
* :func:`analyse_condition` — one condition's :class:`~hoid.frequency.data.FrequencyData`
  (from run files or straight from :mod:`hoid.simulate`).
* :func:`analyse_subject` — a subject folder of run files (``DATA_DIR/<subject>``).
* :func:`analysis.output.write_outputs` — tables (Parquet + CSV), frequency data and the HTML report,
  written atomically into ``OUT/<subject>/``.

Identification: every method of :func:`hoid.identify.available_methods` (or those asked
for) runs on the run-averaged data with its remnant set limited to ``omega_max_fit``.
A method that cannot run on the data (it needs a disturbance and the runs have none,
or it fits other plant kinds; :meth:`hoid.identify.Method.not_applicable`) is reported
as not applicable; a method that fails is reported with its error, and the others still
run.  Every method that takes an option of :data:`DEFAULT_OPTIONS` gets its value
unless others are given: the SSID candidate-pool density d_CP = 5 (its pool grows with
the density; the thesis' full pool takes seconds to minutes per fit).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from analysis.crossover import forcing_bandwidth, forcing_spectrum, mcruer_prediction
from hoid.frequency.describing import DescribingFunctions, describing_functions
from analysis.fourier import average_condition
from analysis.grouping import forcing_groups
from analysis.loading import MeasurementRun, SubjectRuns, select_runs
from analysis.remnant import VarianceParts, variance_decomposition
from hoid.errors import DataError, HoidError, check_option
from hoid.frequency.data import FrequencyData
from hoid.identify import IdentificationResult, available_methods, get_method
from hoid.metrics import NO_CROSSOVER, Crossover, fitted_crossover
from hoid.models.operator import model_for_plant
from hoid.models.plants import OPERATOR_PLANT_KINDS

Progress = Callable[[str], None]

__all__ = ["FitResult", "ConditionResult", "SubjectResult", "analyse_condition",
           "analyse_subject", "DEFAULT_OPTIONS", "resolve_methods"]

#: Option values given to every method that accepts the option, unless the caller gives
#: its own.  The NM methods run with their own defaults (100 seeded starts; well under a
#: second each).  The candidate-pool density of SSID is coarse: its pool grows as
#: density^n_par (Paper I Eqs. 20–21).
DEFAULT_OPTIONS: dict[str, Any] = {"density": 5}


@dataclass
class FitResult:
    """One method on one condition: its result or why there is none."""

    method: str
    status: str                        # "ok", "not applicable", "failed"
    result: IdentificationResult | None = None
    message: str = ""
    vaf_forcing: float = float("nan")  # Paper II Eq. 15 at ω_t ∪ ω_d, %
    vaf_all: float = float("nan")      # ... plus ω_n up to the highest forcing frequency
    margins_t: Crossover | None = None
    margins_d: Crossover | None = None
    wall_time: float = 0.0
    #: the fit's verdict and reasons (:func:`analysis.fitcheck.check_fit`)
    verdict: Any = None
    #: the leave-one-run-out refits (:class:`hoid.identify.resampling.Folds`), None without
    folds: Any = None
    validation_vaf: float = float("nan")  # mean held-out VAF of the fold fits, ω_t ∪ ω_d, %
    reference_vaf: float = float("nan")   # the all-runs fit on the same single runs, %
    fold_time: float = 0.0                # s, the leave-one-run-out fits


@dataclass
class ConditionResult:
    """Everything computed for one condition."""

    condition: str
    data: FrequencyData
    dfs: DescribingFunctions
    var_u: VarianceParts
    var_e: VarianceParts
    margins_t: Crossover
    margins_d: Crossover
    mcruer_t: dict[str, float]
    mcruer_d: dict[str, float]
    omega_i_t: float
    omega_i_d: float
    fits: list[FitResult] = field(default_factory=list)
    #: the method whose good fit the held-out runs support best ("" if none)
    best_on_held_out: str = ""
    files: list[str] = field(default_factory=list)
    #: quality record of each measurement run (status, timing; :func:`run_quality`)
    quality: list[dict[str, Any]] = field(default_factory=list)
    #: decimated time traces of the first measurement run: t (s), f_t, f_d, x, e, u (inch)
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    #: true parameters when the runs come from the virtual operator (else empty)
    true_params: dict[str, float] = field(default_factory=dict)
    #: operator model (equalisation) fitted; "" when none fits this plant
    model: str = ""
    #: that model (:class:`hoid.models.operator.PreviewModel`), None when none fits
    operator: Any = None

    @property
    def noise_ratio(self) -> np.ndarray:
        """Per-run σ²_un/σ²_u."""
        return self.var_u.remnant_ratio

    @property
    def var_forcing(self) -> float:
        """σ²_ft + σ²_fd of the forcing functions, inch² (App. 7.1 normalises e by it)."""
        fd = self.data
        v = 0.5 * float(np.sum(np.abs(fd.coefs["t"]["f_t"]) ** 2))
        if fd.has_disturbance:
            v += 0.5 * float(np.sum(np.abs(fd.coefs["d"]["f_d"]) ** 2))
        return v


@dataclass
class SubjectResult:
    """All conditions of one subject, plus what was skipped or refused."""

    subject: str
    conditions: list[ConditionResult]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    errors: list[tuple[str, str]] = field(default_factory=list)
    methods: tuple[str, ...] = ()
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)


def resolve_methods(methods: Sequence[str] | str | None) -> tuple[str, ...]:
    """Method names to run: ``None``/``"all"`` → every registered one; ``"none"`` → none."""
    if methods is None or methods == "all":
        return tuple(available_methods())
    if methods == "none":
        return ()
    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    for m in methods:
        get_method(m)  # raises ParameterError naming the valid ones
    return tuple(methods)


def _fit(fd_fit: FrequencyData, fd_full: FrequencyData, method: str,
         options: Mapping[str, Any], model=None, fit_check=None) -> FitResult:
    from analysis.fitcheck import check_fit

    return check_fit(_fit_only(fd_fit, fd_full, method, options, model), fd_fit, fd_full, options, fit_check)


def _fit_only(fd_fit: FrequencyData, fd_full: FrequencyData, method: str,
              options: Mapping[str, Any], model=None) -> FitResult:
    from hoid.frequency.umethod import vaf_of

    t0 = time.perf_counter()
    m = get_method(method)
    why = m.not_applicable(fd_fit)
    if why is not None:
        return FitResult(method, "not applicable", message=why)
    try:
        res = m(fd_fit, **options)
    except Exception as exc:  # a broken method must not stop the others
        return FitResult(method, "failed", message=f"{type(exc).__name__}: {exc}",
                         wall_time=time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    try:
        model = model if model is not None else model_for_plant(fd_fit.plant.kind, fd_fit.preview_time)
        theta = model.vector({k: float(v) for k, v in res.params.items()})
    except (HoidError, ValueError) as exc:
        return FitResult(method, "ok", res, message=f"fitted loop not evaluated: {exc}", wall_time=wall)
    out = FitResult(method, "ok", res, wall_time=wall)
    out.vaf_forcing = vaf_of(fd_full, model, theta, frequencies="forcing")
    out.vaf_all = vaf_of(fd_full, model, theta, frequencies="all")
    out.margins_t = fitted_crossover(fd_fit.plant, model, theta, loop="target", omega_range=(0.05, 50.0))
    out.margins_d = fitted_crossover(fd_fit.plant, model, theta, loop="disturbance", omega_range=(0.05, 50.0))
    return out


def _bandwidths(fd: FrequencyData) -> tuple[float, float]:
    """ω_i of the target and (own spectrum of the) disturbance, rad/s."""
    w_t = forcing_bandwidth(fd.omega_t, forcing_spectrum(fd.omega_t, np.abs(fd.coefs["t"]["f_t"])))
    if not fd.has_disturbance:
        return w_t, float("nan")
    scaling = str(fd.meta.get("disturbance_scaling") or "plant_input")
    own = forcing_spectrum(fd.omega_d, np.abs(fd.coefs["d"]["f_d"]), scaling=scaling, plant=fd.plant)
    return w_t, forcing_bandwidth(fd.omega_d, own)


def analyse_condition(fd: FrequencyData, *, condition: str | None = None,
                      methods: Sequence[str] | str | None = None,
                      method_options: Mapping[str, Mapping[str, Any]] | None = None,
                      interpolation: str = "linear", normalise: bool = True,
                      omega_max_fit: float | None = None,
                      files: Sequence[str] = (), progress: Progress | None = None,
                      operator_model: str | None = None, fit_check=None,
                      u_weights: str = "uniform") -> ConditionResult:
    """Analyse one condition's frequency data.

    Parameters
    ----------
    fd : FrequencyData
        Run-averaged data; with per-run coefficients for spreads and per-run remnant
        ratios, and with remnant harmonics up to Nyquist for the variance decomposition.
    condition : str, optional
        Name (default ``fd.meta["condition"]``).
    methods : sequence of str, "all" or "none"
        Identification methods (default every registered one).
    method_options : mapping, optional
        Per-method keyword options (by method name), merged over :data:`DEFAULT_OPTIONS`.
    interpolation, normalise
        Multi-loop FC settings (:func:`hoid.frequency.describing.open_loop_dfs`).
    omega_max_fit : float, optional
        Highest remnant frequency given to the methods, rad/s (default: the highest
        forcing frequency, rounded up to a harmonic).
    progress : callable, optional
        Called with one line per step (condition × method), e.g. to print progress.
    operator_model : {"gain", "SI", "DI"}, optional
        Operator equalisation to fit when the plant is none of the standard kinds
        (default ``fd.meta["operator_model"]``).  A num/den plant equal to a gain, SI
        or DI is treated as that kind; for any other plant without a named model the
        methods are reported "not applicable" and the rest of the analysis still runs.
    fit_check : analysis.fitcheck.FitCheck, optional
        Interval estimator, fold fits and verdict thresholds (default ``FitCheck()``).
    u_weights : {"uniform", "sml"}
        Row weights of the U methods: "uniform" (Paper II Eq. 8 as printed) or "sml"
        (each residual divided by its run-to-run standard deviation,
        :mod:`hoid.identify.rows`; needs >= 3 runs in the condition).
    """
    from hoid.identify.rows import U_METHODS, U_WEIGHTS

    check_option("u_weights", u_weights, U_WEIGHTS)
    name = condition or str(fd.meta.get("condition", "condition"))
    from analysis.importing import canonical_plant

    fd = replace(fd, plant=canonical_plant(fd.plant))
    dfs = describing_functions(fd, interpolation=interpolation, normalise=normalise)
    var_u = variance_decomposition(fd, "u")
    var_e = variance_decomposition(fd, "e")
    m_t = dfs.response("H_ol_t").margins()
    m_d = dfs.response("H_ol_d").margins() if "H_ol_d" in dfs.responses else NO_CROSSOVER
    w_i_t, w_i_d = _bandwidths(fd)
    kind = fd.plant.kind
    try:
        mc_t = mcruer_prediction(kind, w_i_t)
        mc_d = mcruer_prediction(kind, w_i_d) if fd.has_disturbance else {}
    except HoidError:
        mc_t, mc_d = {}, {}
    res = ConditionResult(name, fd, dfs, var_u, var_e, m_t, m_d, mc_t, mc_d, w_i_t, w_i_d,
                          files=list(files))
    top = float(np.max(np.concatenate([fd.omega_t, fd.omega_d]))) if omega_max_fit is None else omega_max_fit
    fd_fit = fd.remnant_limited(top + 1e-9)
    names = resolve_methods(methods)
    opts_all: dict[str, dict[str, Any]] = {}
    for m in names:
        meth = get_method(m)
        opts_all[m] = {k: v for k, v in DEFAULT_OPTIONS.items() if meth.accepts(k)}
        if meth.accepts("interpolation"):  # the FC describing functions of OLDF, as above
            opts_all[m]["interpolation"] = interpolation
        if meth.accepts("normalise") and not normalise:  # raw coefficients, as above
            opts_all[m]["normalise"] = False
        if m in U_METHODS and u_weights != "uniform":
            opts_all[m]["weights"] = u_weights
        opts_all[m].update((method_options or {}).get(m, {}))
    named = operator_model or fd.meta.get("operator_model")
    try:
        if kind in OPERATOR_PLANT_KINDS:
            model = model_for_plant(kind, fd.preview_time)
        elif named:
            from hoid.models.operator import PreviewModel

            model = PreviewModel(str(named), "pursuit" if fd.preview_time == 0 else "preview")
            for m in names:   # methods that take an operator model get the named one
                if get_method(m).accepts("model"):
                    opts_all[m].setdefault("model", model)
        else:
            raise DataError(f"plant {fd.plant.describe()} is not a gain, 1/s or 1/s²; name the operator "
                            "model to fit (--operator-model gain|SI|DI, run metadata extra.operator_model)")
    except (HoidError, ValueError) as exc:
        res.model = ""
        for m in names:
            res.fits.append(_fit_check_na(FitResult(m, "not applicable", message=str(exc))))
        return res
    res.model = repr(model)
    res.operator = model
    for m in names:
        if progress is not None:
            progress(f"{name}: {m}")
        res.fits.append(_fit(fd_fit, fd, m, opts_all.get(m, {}), model, fit_check))
    from analysis.fitcheck import best_on_held_out

    res.best_on_held_out = best_on_held_out(res.fits)
    return res


def _fit_check_na(fit: FitResult) -> FitResult:
    from analysis.fitcheck import check_fit

    return check_fit(fit, None, None, {})


def _true_params(meta: Mapping[str, Any]) -> dict[str, float]:
    inp = meta.get("input") or {}
    if inp.get("kind") != "virtual":
        return {}
    v = inp.get("virtual") or {}
    theta = v.get("theta") or v.get("parameters") or {}
    try:
        return {str(k): float(x) for k, x in theta.items()}
    except (TypeError, ValueError):
        return {}


#: Time traces in the report are decimated to about this rate, Hz.
TRACE_FS = 20.0


def _traces(run: MeasurementRun) -> dict[str, np.ndarray]:
    step = max(1, int(round(run.fs / TRACE_FS)))
    out = {k: np.asarray(run.signals[k][::step], float) for k in ("t", "f_t", "f_d", "x", "e", "u")}
    out["run_in"] = np.asarray(run.run_in, float)
    return out


def _skipped_quality(root: Path, skipped: Sequence[tuple[str, str]],
                     manifest: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Quality rows of runs not used: from their metadata, else from the manifest record."""
    from analysis.grouping import run_quality
    from experiment.runfile import read_meta

    by_file = {r.get("file"): r for r in (manifest or {}).get("runs", []) or []}
    rows = []
    for f, _ in skipped:
        try:
            rows.append(run_quality(read_meta(root / f), f))
        except Exception:  # unreadable or missing: what the manifest recorded
            r = by_file.get(f)
            if r is not None:
                rows.append({"file": f, "condition": r.get("condition", ""), "phase": r.get("phase", ""),
                             "status": r.get("status", ""), "status_reason": r.get("reason") or "file unreadable",
                             "missed_steps": r.get("missed_steps"), "doubled_steps": None,
                             "lateness_p99_ms": r.get("lateness_p99_ms"), "lateness_max_ms": None,
                             "frames_per_s": None, "frame_interval_ms_p99": None,
                             "frames_skipped": None, "input_age_ms_p50": None,
                             "input_age_ms_p99": None, "display_delay_ms_p50": None,
                             "display_delay_ms_p99": None,
                             "timing_mode": "", "timing_ok": None, "timing_reasons": ""})
    return rows


def _manifest(root: Path) -> dict[str, Any]:
    import json

    try:
        return json.loads((root / "session.json").read_text())
    except (OSError, ValueError):
        return {}


def analyse_runs(runs: SubjectRuns, *, progress: Progress | None = None, **kwargs: Any) -> SubjectResult:
    """Analyse already selected runs (see :func:`analyse_subject` for options)."""
    from analysis.grouping import run_quality, training_curve

    t0 = time.perf_counter()
    conds: list[ConditionResult] = []
    errors = list(runs.errors)
    notes: list[str] = []
    manifest = _manifest(runs.root)
    used = {r.path.name for rs in runs.runs.values() for r in rs}
    # every measurement run not used: skipped by status (incl. "timing"), or only in the manifest
    unused = [(f, "") for f, _ in runs.skipped]
    unused += [(str(r.get("file")), "") for r in manifest.get("runs", []) or []
               if r.get("phase") == "measurement" and r.get("file") and r.get("file") not in used
               and r.get("file") not in {f for f, _ in runs.skipped}]
    skipped_q = _skipped_quality(runs.root, unused, manifest)
    n_cond = len(runs.order)
    for ci, name in enumerate(runs.order, start=1):
        groups, msgs = forcing_groups(name, runs.runs[name])
        notes += msgs
        for gname, group in groups:
            files = [r.path.name for r in group]
            if progress is not None:
                progress(f"condition {ci}/{n_cond} {gname}: {len(group)} runs")
            try:
                singles = [r.frequency_data() for r in group]
                dsrc = (group[0].meta["forcing"].get("disturbance") or {}).get("source") or {}
                extra = group[0].meta.get("extra") or {}
                fd = average_condition(singles, meta={"subject": runs.subject, "condition": gname,
                                                       "files": files,
                                                       "disturbance_scaling": dsrc.get("scaling", "plant_input"),
                                                       "operator_model": extra.get("operator_model")})
                c = analyse_condition(fd, condition=gname, files=files, progress=progress, **kwargs)
                c.quality = [run_quality(r.meta, r.path.name) for r in group] + \
                    [q for q in skipped_q if q["condition"] == name]
                c.traces = _traces(group[0])
                c.true_params = _true_params(group[0].meta)
                conds.append(c)
            except HoidError as exc:
                errors.append((gname, f"condition {gname!r}: {exc}"))
            except Exception as exc:  # keep the other conditions
                errors.append((gname, f"condition {gname!r}: {type(exc).__name__}: {exc}\n"
                                      f"{traceback.format_exc(limit=3)}"))
    methods = resolve_methods(kwargs.get("methods"))
    from analysis.fitcheck import FitCheck

    return SubjectResult(runs.subject, conds, runs.skipped, errors, methods,
                         time.perf_counter() - t0, {"source": runs.source, "root": str(runs.root),
                                                    "fit_check": (kwargs.get("fit_check") or FitCheck()).to_dict(),
                                                    "metadata_subjects": sorted(runs.metadata_subjects),
                                                    "unverifiable": list(runs.unverifiable),
                                                    "session_order": runs.session_order,
                                                    "notes": notes,
                                                    "training": training_curve(manifest),
                                                    "training_rule": (manifest.get("plan") or {}).get("rule"),
                                                    "unassigned_quality": [q for q in skipped_q
                                                                           if q["condition"] not in runs.runs]})


def analyse_subject(folder: str | Path, *, include_incomplete: bool = False,
                    **kwargs: Any) -> SubjectResult:
    """Analyse every condition of one subject folder.

    Parameters
    ----------
    folder : path
        ``DATA_DIR/<subject>`` with run files (and normally ``session.json``).
    include_incomplete : bool
        Also use runs whose status is not ``complete``.
    **kwargs
        Passed to :func:`analyse_condition` (methods, method_options, interpolation,
        normalise, omega_max_fit, fit_check) and ``progress`` (a callable given one line per step).

    Raises
    ------
    DataError
        The folder holds no usable measurement run.
    """
    runs = select_runs(folder, include_incomplete=include_incomplete)
    if not runs.runs:
        detail = "; ".join(f"{f}: {m}" for f, m in runs.errors + runs.skipped) or "no measurement runs found"
        raise DataError(f"{folder}: no usable measurement runs ({detail})")
    return analyse_runs(runs, **kwargs)
