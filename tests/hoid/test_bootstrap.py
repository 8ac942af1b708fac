"""The parametric bootstrap of a fit (hoid.identify.bootstrap): data simulated from the
fitted loop with the measured remnant, refits, and the interval they give."""

import numpy as np
import pytest
from scipy import stats

from hoid.errors import DataError, ParameterError
from hoid.identify.bootstrap import Replicates, bootstrap_fits, remnant_power, replicate
from hoid.identify.resampling import with_uncertainty


@pytest.fixture(scope="module")
def si():
    """Three simulated runs of the Paper II SI operator with remnant (NR 0.5), and the
    exact noiseless frequency data of the same loop."""
    from hoid.forcing import load_forcing
    from hoid.models.operator import model_for_plant
    from hoid.models.plants import single_integrator
    from hoid.models.remnant import RemnantSpec
    from hoid.reference import condition
    from hoid.simulate import simulate_frequency, simulate_runs

    fs = load_forcing("bentinck2020")
    model = model_for_plant("SI", 2.0)
    theta = model.vector(condition("paper2_table2", "SI").params)
    plant = single_integrator(1.5)
    data = simulate_runs(plant, model, theta, list(fs.targets[:3]), fs.disturbance,
                         remnant=RemnantSpec(0.5, 0.2), seed=11, preview_time=2.0)
    exact = simulate_frequency(plant, model, theta, fs.targets[0], fs.disturbance, preview_time=2.0)
    return data, exact, model, theta


def test_without_remnant_a_replicate_is_the_exact_loop(si):
    _, exact, model, theta = si
    zero = {s: np.zeros(k.size) for s, k in exact.k.items()}
    syn = replicate(exact, model, theta, zero, np.random.default_rng(0))
    for s in ("t", "d"):
        for sig in ("f_t", "f_d", "u", "x", "e"):
            # the same closed-loop responses evaluated twice: equal to rounding
            np.testing.assert_allclose(syn.coef(sig, s), exact.coef(sig, s), rtol=1e-12, atol=1e-14)
    assert syn.n_runs == exact.n_runs and syn.meta["bootstrap"] is True


def test_replicate_remnant_has_the_measured_power_and_passes_the_plant(si):
    data, _, model, theta = si
    power = remnant_power(data)
    assert {s: p.shape for s, p in power.items()} == {s: k.shape for s, k in data.k.items()}
    assert all(np.all(p > 0) for p in power.values() if p.size)
    rng = np.random.default_rng(5)
    ratios = {s: [] for s in ("t", "d", "n")}
    for _ in range(200):
        syn = replicate(data, model, theta, power, rng)
        back = remnant_power(syn)
        for s in ratios:
            ratios[s].append(back[s] / power[s])
    # remnant_power is unbiased for the power it is given: with 3 runs each forcing-bin
    # estimate is a χ² of 4 real degrees of freedom over 4 (relative sd 1/√2); 200
    # replicates × 10 bins put the mean within ±3·0.71/√2000 = ±4.8 % of 1 (n-set: 3 runs
    # × 6 real dof, far tighter)
    assert np.mean(ratios["t"]) == pytest.approx(1, abs=0.048)
    assert np.mean(ratios["d"]) == pytest.approx(1, abs=0.048)
    assert np.mean(ratios["n"]) == pytest.approx(1, abs=0.01)
    # the remnant's part of X is the plant's response to its part of U, in every run
    syn = replicate(data, model, theta, power, rng)
    clean = replicate(data, model, theta, {s: np.zeros_like(p) for s, p in power.items()}, rng)
    for s in ("t", "d", "n"):
        du = syn.per_run[s]["u"] - clean.per_run[s]["u"]
        dx = syn.per_run[s]["x"] - clean.per_run[s]["x"]
        np.testing.assert_allclose(dx, data.plant.freqresp(data.omega(s))[None, :] * du, rtol=1e-12)
        np.testing.assert_allclose(syn.per_run[s]["e"], syn.per_run[s]["f_t"] - syn.per_run[s]["x"])


def test_remnant_power_needs_two_runs(si):
    _, exact, _, _ = si
    with pytest.raises(DataError, match="needs the per-run coefficients of >= 2 runs; these data hold 1"):
        remnant_power(exact)


def test_bootstrap_stderr_holds_bias_and_scatter():
    # refits 0.1 above the fit on average with sd 0.2 (population): RMS = √(0.1² + 0.2²)
    est = np.array([[1.3], [0.9], [1.3], [0.9]])
    rep = Replicates("U2_td", ("K_e",), np.array([1.0]), est, ("",) * 4)
    assert rep.stderr()["K_e"] == pytest.approx(np.hypot(0.1, 0.2))
    failed = Replicates("U2_td", ("K_e",), np.array([1.0]), np.array([[1.1], [np.nan]]), ("", "boom"))
    assert failed.n == 1 and failed.stderr() == {}


def test_bootstrap_interval_of_a_fit(si):
    from hoid.identify import get_method

    data, _, _, _ = si
    res = get_method("U2_td")(data, starts=10, seed=3)
    rep = bootstrap_fits("U2_td", data, res, {"starts": 10, "seed": 3}, replicates=6, fold_starts=2)
    assert rep.n == 6 and rep.errors == ("",) * 6 and rep.options["replicates"] == 6
    assert np.all(rep.estimates != rep.centre)    # new remnant each replicate
    again = bootstrap_fits("U2_td", data, res, {"starts": 10, "seed": 3}, replicates=6, fold_starts=2)
    np.testing.assert_array_equal(rep.estimates, again.estimates)   # seeded
    out = with_uncertainty(res, None, estimator="bootstrap", boot=rep)
    assert out.uncertainty_method == "bootstrap"
    assert out.extra["interval_quantile"] == pytest.approx(stats.t.ppf(0.975, 6))
    se = rep.stderr()
    for k in res.params:
        if k in res.at_bound:
            assert k not in out.extra["interval"]
            continue
        lo, hi = out.extra["interval"][k]
        assert hi - res.params[k] == pytest.approx(out.extra["interval_quantile"] * se[k])
        assert lo < res.params[k] < hi
    assert out.extra["bootstrap"]["succeeded"] == 6
    # the other estimators stay beside it
    assert out.extra["stderr_by"]["gauss-newton"] == dict(res.stderr)


def test_only_nelder_mead_methods_are_bootstrapped(si):
    from hoid.identify import get_method

    data, _, _, _ = si
    res = get_method("U2_td")(data, starts=4, seed=1)
    with pytest.raises(ParameterError, match="method 'SSID' cannot be bootstrapped"):
        bootstrap_fits("SSID", data, res)
    with pytest.raises(ParameterError, match="replicates=1 must be an integer >= 2"):
        bootstrap_fits("U2_td", data, res, replicates=1)


def test_assess_runs_the_bootstrap_when_it_is_the_reported_estimator(si):
    from hoid.frequency.umethod import vaf_of
    from hoid.identify import get_method
    from hoid.identify.verdict import assess

    data, _, model, _ = si
    opts = {"starts": 6, "seed": 2}
    res = get_method("U2_td")(data, **opts)
    vaf = float(vaf_of(data, model, res.vector(model.names), frequencies="forcing"))
    a = assess("U2_td", data, res, opts, vaf=vaf, estimator="bootstrap", fold_starts=2, replicates=4)
    assert a.estimator == "bootstrap" and a.result.uncertainty_method == "bootstrap"
    assert a.result.extra["bootstrap"]["replicates"] == 4
    assert a.folds is not None                    # the validation still comes from the folds
    j = assess("U2_td", data, res, opts, vaf=vaf, estimator="jackknife", fold_starts=2)
    assert "bootstrap" not in j.result.extra      # computed only when it is reported
