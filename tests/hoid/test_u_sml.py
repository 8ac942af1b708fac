"""The U methods' sample-maximum-likelihood weighting (``weights="sml"``): each residual
of Paper II Eq. 8 divided by its run-to-run standard deviation."""

import dataclasses

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.frequency.umethod import u_terms
from hoid.identify.bootstrap import remnant_power, replicate
from hoid.identify.calibrated import variant
from hoid.identify.registry import get_method
from hoid.identify.rows import build_rows
from hoid.nm.cost import Cost
from hoid.nm.scenarios import noisy_data, reference_case


@pytest.fixture(scope="module")
def di_target_only():
    """Five time-domain runs of the DI reference case with remnant (NR 0.75), target only."""
    return noisy_data("DI", 0.75, seed=3, disturbance=False)


def test_scatter_is_the_variance_of_the_run_average(di_target_only):
    d = di_target_only
    r = u_terms(d, ["t", "n"], None, scatter=True)
    u = np.concatenate([d.per_run[s]["u"] for s in ("t", "n")], axis=1)
    x = np.concatenate([d.per_run[s]["x"] for s in ("t", "n")], axis=1)
    m = d.n_runs
    # by hand: the sample (co)variance of the runs over M, the variance of their mean
    np.testing.assert_allclose(r["s_uu"], np.var(u, axis=0, ddof=1) / m, rtol=1e-12)
    np.testing.assert_allclose(r["s_xx"], np.var(x, axis=0, ddof=1) / m, rtol=1e-12)
    du, dx = u - u.mean(axis=0), x - x.mean(axis=0)
    np.testing.assert_allclose(r["c_xu"], np.sum(dx * np.conj(du), axis=0) / (m * (m - 1)), rtol=1e-12)


def test_residuals_are_divided_by_their_own_standard_deviation(di_target_only):
    d = di_target_only
    _, model, theta = reference_case("DI")
    plain = Cost(model, build_rows("U1_t", d), "numpy")
    sml = Cost(model, build_rows("U1_t", d, weights="sml"), "numpy")
    th = np.vstack([theta, theta * 1.2])
    # the per-run residuals' scatter, by hand, at each theta
    w = d.omega("t")
    H, P = model.H_oe(w, th), model.H_op(w, th)
    ft = d.per_run["t"]["f_t"]
    eps_runs = d.per_run["t"]["u"][None] - H[:, None] * (P[:, None] * ft[None] - d.per_run["t"]["x"][None])
    sd = np.sqrt(np.var(eps_runs, axis=1, ddof=1) / d.n_runs)
    np.testing.assert_allclose(sml.residuals(th), plain.residuals(th) / sd, rtol=1e-10)
    # the compiled kernel gives the same cost (rounding only)
    np.testing.assert_allclose(Cost(model, build_rows("U1_t", d, weights="sml"))(th), sml(th), rtol=1e-12)


def test_remnant_rows_carry_no_operator_information():
    # At a remnant-only frequency the loop gives X = H_ce·U exactly, so U/X = 1/H_ce says
    # nothing about the operator: with the noise model each such row's normalised residual
    # is |Ū|²/s_uu at every theta.  U1_n's cost then differs from U1_t's by a constant.
    _, model, theta = reference_case("DI")
    base = noisy_data("DI", 0.5, seed=4, disturbance=False)
    d = replicate(base, model, theta, remnant_power(base), np.random.default_rng(2))
    rng = np.random.default_rng(5)
    lo, hi = np.array(model.spec.lower), np.array(model.spec.upper)
    th = lo + rng.random((12, lo.size)) * (hi - lo)
    c_t = Cost(model, build_rows("U1_t", d, weights="sml"), "numpy")
    c_n = Cost(model, build_rows("U1_n", d, weights="sml"), "numpy")
    diff = c_n(th) / c_n._inv_energy - c_t(th) / c_t._inv_energy
    # a constant to rounding (1e-9 of the cost's size: the rows' sums are ~1e2 to 1e6)
    assert np.ptp(diff) < 1e-9 * np.max(np.abs(c_n(th) / c_n._inv_energy))
    # while least squares on the same rows is not: U1_n pulls H_oe towards -1/H_ce
    lt = Cost(model, build_rows("U1_t", d), "numpy")
    ln = Cost(model, build_rows("U1_n", d), "numpy")
    ldiff = ln(th) / ln._inv_energy - lt(th) / lt._inv_energy
    assert np.ptp(ldiff) > 1e3 * np.ptp(diff)


def test_sml_removes_the_bias_of_the_remnant_in_x(di_target_only):
    # Ten data sets simulated from the true operator with the remnant power of NR 0.75
    # DI runs (hoid.identify.bootstrap.replicate: the closed loop in the frequency domain,
    # 5 runs each).  Least squares on Eq. 8 puts K_e about 0.22 low (measured -0.221,
    # standard error of the mean 0.003); the sample-ML weighting has no bias beyond its
    # scatter (measured -0.013 ± 0.06).
    _, model, theta = reference_case("DI")
    power = remnant_power(di_target_only)
    rng = np.random.default_rng(11)
    m = get_method("U1_t")
    err = {"uniform": [], "sml": []}
    for i in range(10):
        d = replicate(di_target_only, model, theta, power, rng)
        for w in err:
            err[w].append(m(d, starts=20, seed=i, weights=w).vector(model.names) - theta)
    k = model.names.index("K_e")
    ls, sml = np.array(err["uniform"])[:, k], np.array(err["sml"])[:, k]
    assert ls.mean() < -0.15 and ls.max() < -0.1
    assert abs(sml.mean()) < 3 * sml.std(ddof=1) / np.sqrt(sml.size)


def test_sml_is_refused_where_it_cannot_apply(di_target_only):
    with pytest.raises(ParameterError, match="weights='sml' weights the U rows.*U1_t, U2_td, U1_n, U2_n"):
        build_rows("CLDF_t", di_target_only, weights="sml")
    two = dataclasses.replace(di_target_only, n_runs=2,
                              per_run={s: {k: v[:2] for k, v in p.items()} for s, p in di_target_only.per_run.items()})
    with pytest.raises(DataError, match=r"per-run coefficients of >= 3 runs; these data hold 2 run\(s\)"):
        build_rows("U1_t", two, weights="sml")
    one = dataclasses.replace(di_target_only, n_runs=1, per_run=None)
    with pytest.raises(DataError, match=r"hold 1 run\(s\) without per-run coefficients"):
        build_rows("U2_n" if one.has_disturbance else "U1_n", one, weights="sml")


def test_sml_fits_are_keyed_on_their_own():
    assert variant("U1_t", {"weights": "sml"}) == "U1_t+sml"
    assert variant("U2_n", {"weights": "uniform"}) == "U2_n"
    assert variant("CLDF_t", {"weights": "sml"}) == "CLDF_t"
    assert variant("OLDF", {"interpolation": "polar", "normalise": False}) == "OLDF+polar+raw"


def test_identify_cli_weights_the_u_methods_only(tmp_path):
    import json
    import subprocess
    import sys

    path = tmp_path / "fd.parquet"
    noisy_data("DI", 0.5, seed=2).to_parquet(path)
    proc = subprocess.run([sys.executable, "-m", "hoid", "identify", str(path), "--methods", "all",
                           "--weights", "sml", "--starts", "4", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = {r["method"]: r for r in json.loads(proc.stdout)["results"]}
    assert set(res) >= {"CLDF_t", "CLDF_td", "OLDF", "U1_t", "U2_td", "U1_n", "U2_n"}
    for m, r in res.items():
        want = "sml" if m.startswith("U") else "uniform"
        assert r["extra"]["weights"] == want, m
