"""A verdict on every fit, and the leave-one-run-out refits behind its jackknife interval
and validation VAF (hoid.identify.verdict, hoid.identify.resampling)."""

import dataclasses

import numpy as np
import pytest
from scipy import stats

from hoid.errors import DataError, ParameterError
from hoid.identify.resampling import (Folds, held_out, jackknife_stderr, leave_one_out,
                                      leave_one_out_fits, quantile, with_uncertainty)
from hoid.identify.result import IdentificationResult
from hoid.identify.verdict import DEFAULT_THRESHOLDS, Thresholds, judge


def _result(params, *, stderr=None, at_bound=(), converged=True, q=2.0, cost=0.01):
    return IdentificationResult("U2_td", dict(params), {k: "-" for k in params}, cost,
                                converged=converged, at_bound=tuple(at_bound),
                                stderr=dict(stderr or {}), uncertainty_method="jackknife" if stderr else "",
                                extra={"interval_quantile": q})


GOOD = {"K_e": 1.2, "tau_v": 0.25, "tau_f": 0.6}
SE = {"K_e": 0.05, "tau_v": 0.01, "tau_f": 0.02}


def test_a_well_determined_fit_is_good():
    v = judge(_result(GOOD, stderr=SE), vaf=95.0, validation_vaf=93.0, reference_vaf=94.0)
    assert v.verdict == "good" and v.reasons == () and v.text == "good"


def test_a_parameter_on_a_bound_is_never_good():
    v = judge(_result(GOOD, stderr=SE, at_bound=("tau_f",)), vaf=99.0)
    assert v.verdict == "doubtful" and v.reasons == ("at_bound:tau_f",)
    assert v.text == "doubtful: at_bound:tau_f"


def test_an_interval_wider_than_its_estimate_is_never_good():
    # half-width q·se = 2·0.61 = 1.22 > |1.2|: unidentified; 2·0.59 = 1.18 < 1.2: not
    wide = judge(_result(GOOD, stderr=dict(SE, K_e=0.61)), vaf=95.0)
    assert wide.verdict == "doubtful" and wide.reasons == ("unidentified:K_e",)
    assert judge(_result(GOOD, stderr=dict(SE, K_e=0.59)), vaf=95.0).good
    # an infinite standard error (a direction the data do not determine)
    inf = judge(_result(GOOD, stderr=dict(SE, tau_v=np.inf)), vaf=95.0)
    assert inf.reasons == ("unidentified:tau_v",)
    # the threshold is an option
    strict = Thresholds(max_halfwidth_ratio=0.05)
    assert "unidentified:K_e" in judge(_result(GOOD, stderr=SE), vaf=95.0, thresholds=strict).reasons


def test_fit_quality_reasons():
    r = _result(GOOD, stderr=SE)
    assert judge(r, vaf=59.9).reasons == ("low_vaf",)
    assert judge(r, vaf=60.0).good
    assert judge(r, vaf=95.0, validation_vaf=80.0, reference_vaf=90.1).reasons == ("validation_drop",)
    assert judge(r, vaf=95.0, validation_vaf=80.0, reference_vaf=90.0).good  # exactly 10 points: allowed
    assert judge(_result(GOOD, stderr=SE, converged=False), vaf=95.0).reasons == ("optimiser",)
    assert judge(_result(GOOD), vaf=95.0).reasons == ("no_interval",)
    both = judge(_result(GOOD, stderr=dict(SE, K_e=5.0), at_bound=("tau_f",)), vaf=50.0)
    assert both.reasons == ("at_bound:tau_f", "unidentified:K_e", "low_vaf")


def test_failed_fits():
    assert judge(None, vaf=np.nan, error="boom").text == "failed: error"
    assert judge(_result(GOOD, stderr=SE), vaf=-16.9).text == "failed: negative_vaf"
    assert judge(_result(dict(GOOD, K_e=np.nan), stderr=SE), vaf=90.0).verdict == "failed"


def test_thresholds_are_checked():
    with pytest.raises(ParameterError, match="max_halfwidth_ratio"):
        Thresholds(max_halfwidth_ratio=0.0)
    with pytest.raises(ParameterError, match="min_vaf"):
        Thresholds(min_vaf=float("nan"))
    t = DEFAULT_THRESHOLDS.with_overrides(min_vaf=70, max_validation_drop=None)
    assert t.min_vaf == 70.0 and t.max_validation_drop == DEFAULT_THRESHOLDS.max_validation_drop


def test_jackknife_of_the_mean_is_the_standard_error_of_the_mean():
    # Known answer: for the sample mean the leave-one-out estimates are
    # (n·x̄ − x_i)/(n − 1) and the jackknife standard error is exactly s/√n.
    x = np.array([[1.0, 10.0], [2.5, 12.0], [1.7, 9.0], [3.1, 11.5], [0.4, 10.5]])
    n = x.shape[0]
    loo = (x.sum(axis=0) - x) / (n - 1)
    f = Folds("m", ("a", "b"), loo, np.zeros(n), np.zeros(n), ("",) * n)
    se = jackknife_stderr(f)
    np.testing.assert_allclose([se["a"], se["b"]], x.std(axis=0, ddof=1) / np.sqrt(n), rtol=1e-12)
    # two successful folds are too few for an interval with a t quantile
    f2 = dataclasses.replace(f, estimates=np.vstack([loo[:2], np.full((3, 2), np.nan)]))
    assert jackknife_stderr(f2) == {}
    assert quantile("jackknife", 4) == pytest.approx(stats.t.ppf(0.975, 4))
    assert quantile("gauss-newton", None) == pytest.approx(1.959964, abs=1e-6)


@pytest.fixture(scope="module")
def noisy_si():
    """Three simulated runs of the Paper II SI operator with remnant (NR 0.5)."""
    from hoid.forcing import load_forcing
    from hoid.models.operator import model_for_plant
    from hoid.models.plants import single_integrator
    from hoid.models.remnant import RemnantSpec
    from hoid.reference import condition
    from hoid.simulate import simulate_runs

    fs = load_forcing("bentinck2020")
    model = model_for_plant("SI", 2.0)
    cond = condition("paper2_table2", "SI")
    theta = model.vector(cond.params)
    data = simulate_runs(single_integrator(1.5), model, theta, list(fs.targets[:3]), fs.disturbance,
                         remnant=RemnantSpec(0.5, 0.2), seed=11, preview_time=2.0)
    return data, model, theta


def test_leave_one_out_and_held_out_runs(noisy_si):
    data, _, _ = noisy_si
    loo = leave_one_out(data, 1)
    np.testing.assert_allclose(loo.coefs["d"]["u"], (data.per_run["d"]["u"][0] + data.per_run["d"]["u"][2]) / 2)
    assert loo.n_runs == 2 and loo.per_run["t"]["x"].shape[0] == 2
    one = held_out(data, 2)
    np.testing.assert_array_equal(one.coefs["n"]["u"], data.per_run["n"]["u"][2])
    assert one.n_runs == 1 and one.per_run is None
    single = dataclasses.replace(data, per_run=None)
    with pytest.raises(DataError, match="per-run coefficients of >= 2 runs"):
        leave_one_out(single, 0)


def test_fold_fits_give_the_jackknife_and_the_validation_vaf(noisy_si):
    from hoid.identify import get_method

    data, model, theta = noisy_si
    res = get_method("U2_td")(data, starts=10, seed=3)
    folds = leave_one_out_fits("U2_td", data, res, {"starts": 10, "seed": 3}, fold_starts=3)
    assert folds.n == 3 and folds.errors == ("", "", "")
    assert folds.options["fold_starts"] == 3 and "starts" not in folds.options
    # every fold estimate differs from the all-runs one (different data), none wildly
    full = res.vector(folds.names)
    assert np.all(folds.estimates != full)
    # on average the fold models fit their held-out run worse than the all-runs model
    # fits it (that model saw the run); on data of the true model structure the drop is
    # small (< 10 points: the verdict's threshold; observed 1-3, a regression tripwire)
    assert 0 < folds.reference - folds.validation < 10
    out = with_uncertainty(res, folds)
    assert out.uncertainty_method == "jackknife"
    assert out.extra["stderr_by"]["gauss-newton"] == dict(res.stderr)
    assert out.extra["interval_quantile"] == pytest.approx(stats.t.ppf(0.975, 2))
    lo, hi = out.extra["interval"]["K_e"]
    assert lo < out.params["K_e"] < hi
    assert hi - out.params["K_e"] == pytest.approx(out.extra["interval_quantile"] * out.stderr["K_e"])
    gn = with_uncertainty(res, folds, estimator="gauss-newton")
    assert gn.uncertainty_method == "gauss-newton" and gn.stderr == dict(res.stderr)
    none = with_uncertainty(res, None)
    assert none.stderr == {} and none.uncertainty_method == "" and none.extra["interval"] == {}


def test_ssid_intervals_come_from_the_runs_and_include_the_grid_step(noisy_si):
    from hoid.identify import get_method
    from hoid.identify.resampling import grid_variance

    data, _, _ = noisy_si
    opts = {"density": 1, "progress": False, "parallel": False}
    res = get_method("SSID")(data, **opts)
    assert res.stderr == {}                      # nothing from a grid-point curvature
    assert with_uncertainty(res, None).stderr == {}
    folds = leave_one_out_fits("SSID", data, res, opts)
    out = with_uncertainty(res, folds)
    assert out.uncertainty_method == "jackknife"
    for k, (lo, hi, n) in res.extra["pool"]["grids"].items():
        if n > 1:   # never finer than the grid: at least the rounding error of one step
            assert out.stderr[k] >= np.sqrt(grid_variance(lo, hi, n)) * (1 - 1e-12)


def test_oldf_intervals_are_judged_by_the_coverage_of_their_own_reading(noisy_si):
    # OLDF's interval coverage depends on how the multi-loop FC DFs are read: only polar
    # interpolation of the raw coefficients reached the target (docs/identification.md)
    from hoid.frequency.umethod import vaf_of
    from hoid.identify import get_method
    from hoid.identify.calibrated import calibrated, coverage, default_estimator, variant
    from hoid.identify.verdict import assess

    assert variant("OLDF", {"interpolation": "linear", "normalise": True}) == "OLDF"
    assert variant("OLDF", {"interpolation": "polar", "normalise": False}) == "OLDF+polar+raw"
    assert variant("U2_td", {"interpolation": "polar", "normalise": False}) == "U2_td"
    for plant in ("SI", "DI"):
        assert calibrated("OLDF+polar+raw", default_estimator("OLDF+polar+raw", plant), plant)
        assert not calibrated("OLDF", default_estimator("OLDF", plant), plant)
    data, model, _ = noisy_si
    seen = {}
    for opts in ({"starts": 6, "seed": 1}, {"starts": 6, "seed": 1, "interpolation": "polar", "normalise": False}):
        res = get_method("OLDF")(data, **opts)
        vaf = float(vaf_of(data, model, res.vector(model.names), frequencies="forcing"))
        a = assess("OLDF", data, res, opts, vaf=vaf, fold_starts=2)
        cal = a.result.extra["calibration"]
        assert cal["plant"] == "SI" and cal["coverage"] == coverage(cal["key"], a.estimator, "SI")
        seen[cal["key"]] = a.verdict.reasons
    assert "uncalibrated_interval" in seen["OLDF"]
    assert "uncalibrated_interval" not in seen["OLDF+polar+raw"]
