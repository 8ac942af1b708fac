"""How sure a fit is: at-bound flags, Gauss–Newton standard errors, the task's bounds,
and the no-polish default of the Nelder–Mead methods (the jackknife over runs:
tests/hoid/test_fit_checks.py)."""

import dataclasses

import numpy as np
import pytest
import statsmodels.api as sm
from scipy import stats

from hoid.frequency.data import FrequencyData
from hoid.identify.bounds import task_spec
from hoid.identify.uncertainty import at_bound, gauss_newton_stderr
from hoid.models.operator import PreviewModel
from hoid.nm.cost import Cost
from hoid.identify.rows import build_rows
from hoid.nm.methods import identify
from hoid.nm.optimizer import multistart_nm
from hoid.nm.scenarios import noiseless_data, reference_case


@pytest.fixture(scope="module")
def clean_di():
    return noiseless_data("DI")


def test_at_bound_flags_within_one_percent_of_range():
    b = {"a": (0.0, 10.0), "b": (1.0, 2.0), "c": (0.0, 1.0)}
    # 0.1 is exactly 1 % of a's range from its lower bound; 1.98 is 2 % from b's upper
    assert at_bound({"a": 0.1, "b": 1.98, "c": 1.0, "K_f": 5.0}, b) == ("a", "c")
    assert at_bound({"a": 0.1001, "b": 1.5, "c": 0.5}, b) == ()


def test_gauss_newton_equals_ols_standard_errors_on_a_linear_model():
    # For a linear model the Gauss–Newton covariance is the OLS covariance exactly.
    rng = np.random.default_rng(3)
    x = np.linspace(0, 1, 30)
    y = 2.0 - 1.5 * x + 0.1 * rng.standard_normal(x.size)
    ols = sm.OLS(y, sm.add_constant(x)).fit()
    se, dof = gauss_newton_stderr(lambda th: th[0] + th[1] * x - y, ols.params, ("a", "b"), (1.0, 1.0))
    assert dof == 28
    # central differences of a linear function are exact to rounding
    np.testing.assert_allclose([se["a"], se["b"]], ols.bse, rtol=1e-6)


def test_gauss_newton_marks_an_undetermined_parameter_infinite():
    x = np.linspace(0, 1, 10)
    se, _ = gauss_newton_stderr(lambda th: th[0] + 0.0 * th[1] + x, np.zeros(2), ("a", "b"), (1, 1))
    assert np.isfinite(se["a"]) and se["b"] == np.inf


def test_no_polish_is_the_default_and_returns_the_best_start(clean_di):
    # Known answer: the default result is the best of the multi-start NM runs as they
    # stopped (the thesis' fminsearch loop), bit for bit; --polish is the option.
    plant, model, theta = reference_case("DI")
    r = identify("CLDF_t", clean_di, starts=8, seed=1)
    cost = Cost(model, build_rows("CLDF_t", clean_di))
    ms = multistart_nm(cost, model.spec.lower, model.spec.upper, starts=8, seed=1, polish=False)
    np.testing.assert_array_equal(r.vector(model.names), ms.x_starts[ms.best_start])
    assert r.extra["polish"] is False and "polished" not in r.message
    p = identify("CLDF_t", clean_di, starts=8, seed=1, polish=True)
    assert p.extra["polish"] is True and "polished" in p.message and p.cost <= r.cost


def test_estimate_on_a_bound_is_flagged(clean_di):
    # tau_v is 0.33 s in the data; a search space starting at 0.36 s pins it there
    # (polished: near a bound the sine map is flat, so the un-polished NM stops a little
    # way off it)
    r = identify("U2_td", clean_di, starts=4, seed=0, bounds={"tau_v": (0.36, 0.4)}, polish=True)
    assert "tau_v" in r.at_bound
    assert r.params["tau_v"] == pytest.approx(0.36, abs=0.01 * 0.04)
    free = identify("U2_td", clean_di, starts=8, seed=1, polish=True)
    assert free.at_bound == ()


def test_look_ahead_bound_is_the_preview_time_shown(clean_di):
    short = dataclasses.replace(clean_di, preview_time=0.5)
    r = identify("U2_td", short, starts=4, seed=0)
    assert r.extra["bounds"]["tau_f"] == [0.3, 0.5]
    assert r.params["tau_f"] <= 0.5
    # a preview shorter than the table's lower limit: tau_f over [0, preview]
    spec = task_spec(PreviewModel("DI", "preview").spec, 0.2)
    i = spec.names.index("tau_f")
    assert (spec.lower[i], spec.upper[i]) == (0.0, 0.2)
    # 2 s preview (Paper II): Table III unchanged
    assert task_spec(PreviewModel("DI", "preview").spec, 2.0) == PreviewModel("DI", "preview").spec
    # pursuit: no look-ahead parameter at all
    assert "tau_f" not in task_spec(PreviewModel("DI", "pursuit").spec, 0.0).names


def _with_u_noise(data: FrequencyData, sigma: float, rng) -> FrequencyData:
    coefs = {s: dict(d) for s, d in data.coefs.items()}
    for s in ("t", "d"):
        u = coefs[s]["u"]
        coefs[s]["u"] = u + sigma * (rng.standard_normal(u.size) + 1j * rng.standard_normal(u.size)) / np.sqrt(2)
    return dataclasses.replace(data, coefs=coefs, per_run=None)


@pytest.mark.slow
def test_gauss_newton_95_percent_interval_coverage_monte_carlo(clean_di):
    # 60 realisations of U2_td data with independent complex Gaussian noise on U (the
    # residual model of the Gauss–Newton approximation; 3 % of the rms |U|).  Each fit
    # starts at the truth (one start, tight tolerances: the estimate, not the search,
    # is under test).  The 95 % interval theta ± t(0.975, dof)·se must contain the truth
    # in 85–100 % of the realisations for every parameter (binomial sd at 95 % and 60
    # draws: 2.8 %), and se must match the Monte-Carlo spread within 30 %.
    plant, model, theta = reference_case("DI")
    truth = model.mapping(theta)
    rows = build_rows("U2_td", clean_di)
    sigma = 0.03 * float(np.sqrt(np.mean(np.abs(rows.y) ** 2)))
    rng = np.random.default_rng(2026)
    n_real = 60
    est, ses, hit = [], [], []
    for _ in range(n_real):
        d = _with_u_noise(clean_di, sigma, rng)
        r = identify("U2_td", d, x0=truth, xatol=1e-9, fatol=1e-15, maxiter=20000)
        assert r.uncertainty_method == "gauss-newton"
        q = stats.t.ppf(0.975, r.extra["stderr_dof"])
        v = r.vector(model.names)
        s = np.array([r.stderr[n] for n in model.names])
        est.append(v)
        ses.append(s)
        hit.append(np.abs(v - theta) <= q * s)
    cover = np.mean(hit, axis=0)
    assert np.all(cover >= 0.85) and np.all(cover <= 1.0), dict(zip(model.names, cover))
    ratio = np.median(ses, axis=0) / np.std(est, axis=0, ddof=1)
    assert np.all(np.abs(ratio - 1) < 0.3), dict(zip(model.names, ratio))


def test_polar_interpolation_reaches_oldf(clean_di):
    # Known answer: OLDF's rows are the multi-loop FC DFs of the requested interpolation
    from hoid.frequency.multiloop import multiloop_fc

    for ip in ("linear", "polar"):
        rows = build_rows("OLDF", clean_di, interpolation=ip)
        _, Hot, Hox, _ = multiloop_fc(clean_di, ip)
        np.testing.assert_array_equal(rows.y, np.concatenate([Hot, Hox]))
    a = identify("OLDF", clean_di, starts=4, seed=0, interpolation="polar")
    b = identify("OLDF", clean_di, starts=4, seed=0)
    assert a.extra["interpolation"] == "polar" and b.extra["interpolation"] == "linear"
    assert a.params != b.params
