"""The NM identification methods on simulated data: recovery, refusal, determinism."""

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.identify import IdentificationResult, available_methods, get_method
from hoid.metrics import mae
from hoid.identify.cost import CostRows
from hoid.identify.rows import METHODS, build_rows
from hoid.nm.cost import Cost
from hoid.nm.methods import identify
from hoid.nm.optimizer import multistart_nm
from hoid.nm.scenarios import noiseless_data, noisy_data, reference_case

U_METHODS = ("U1_t", "U2_td", "U1_n", "U2_n")
# Inside the bounds but away from the Table II values, so nothing depends on them.
OTHER = {"SI": [0.9, 0.18, 10.0, 0.3, 0.8, 0.45, 0.35],
         "DI": [0.5, 1.6, 0.26, 9.0, 0.35, 0.8, 0.7, 0.5]}


@pytest.fixture(scope="module")
def clean():
    return {k: noiseless_data(k) for k in ("SI", "DI")}


@pytest.fixture(scope="module")
def noisy_di():
    # one time-domain realisation, 2 runs, NR 0.5 (remnant frequencies for U*_n)
    return noisy_data("DI", 0.5, seed=7, n_runs=2)


def test_registry_has_every_method_and_lists_names_on_error():
    assert set(METHODS) <= set(available_methods())
    assert get_method("U2_td").__name__ == "identify_U2_td"
    with pytest.raises(ParameterError, match=r"unknown identification method 'U3_td'; valid methods: .*U2_td"):
        get_method("U3_td")


def test_registry_declares_what_each_method_needs_and_takes(clean):
    # Paper II Table I: the single-forcing methods run on target-only data, the others
    # need the disturbance; callers ask the method, never its name
    single = {"SSID", "CLDF_t", "U1_t", "U1_n"}
    for name in available_methods():
        m = get_method(name)
        assert m.needs_disturbance == (name not in single), name
        assert m.data_kind == ("t" if name in single else "td")
        assert m.family == ("ssid" if name == "SSID" else "nelder-mead")
        assert set(m.quick_options) <= set(m.options)
    nm, ssid = get_method("U2_td"), get_method("SSID")
    assert nm.accepts("seed") and nm.accepts("model") and nm.accepts("interpolation")
    assert not ssid.accepts("seed") and ssid.accepts("density")
    assert nm.not_applicable(clean["DI"]) is None
    target_only = noiseless_data("DI", disturbance=False)
    assert "U2_td needs a disturbance" in nm.not_applicable(target_only)
    assert get_method("CLDF_t").not_applicable(target_only) is None
    with pytest.raises(ParameterError, match=r"U2_td: unknown option\(s\) density; valid: .*starts"):
        nm(clean["DI"], density=3)


@pytest.mark.parametrize("kind", ["SI", "DI"])
@pytest.mark.parametrize("method", U_METHODS)
def test_u_methods_recover_noiseless_parameters(clean, kind, method):
    r = identify(method, clean[kind], starts=8, seed=1, polish=True)
    theta = reference_case(kind)[2]
    # issue: MAE < 0.1 %; exact data and a polished optimum give ~1e-8 %
    assert mae(r.vector(reference_case(kind)[1].names), theta) < 0.1
    assert r.cost < 1e-12
    assert r.vaf > 99.9999


def test_recovery_away_from_table_ii():
    data = noiseless_data("DI", theta=OTHER["DI"])
    r = identify("U2_td", data, starts=8, seed=2, polish=True)
    assert mae(r.vector(reference_case("DI")[1].names), OTHER["DI"]) < 0.1


@pytest.mark.parametrize("method", ["CLDF_t", "CLDF_td"])
def test_cldf_on_noiseless_di(clean, method):
    # What is true here (see docs/identification.md): with exact closed-loop DFs the
    # parameters are still determined, so the polished fit reaches zero cost; H1's
    # failure of CLDF_t for DI appears with remnant (next test), not from exact data.
    r = identify(method, clean["DI"], starts=8, seed=1, polish=True)
    assert r.cost < 1e-12
    assert mae(r.vector(reference_case("DI")[1].names), reference_case("DI")[2]) < 0.1


@pytest.mark.slow
def test_cldf_t_is_worse_than_u2_td_with_remnant(noisy_di):
    # H1 (Paper II Sec. V): CLDF_t is worse than U2_td for DI; a statement about the
    # typical fit, so the median over four realisations (NR 0.5, 2 runs each; one
    # realisation can go either way). Measured CLDF_t 28.7 % against U2_td 16.7 %
    # (ratio 1.7): a regression tripwire at 1.3×.
    theta = reference_case("DI")[2]
    names = reference_case("DI")[1].names
    e_cl, e_u = [], []
    for seed in (7, 8, 9, 10):
        d = noisy_di if seed == 7 else noisy_data("DI", 0.5, seed=seed, n_runs=2)
        e_cl.append(mae(identify("CLDF_t", d, starts=12, seed=0).vector(names), theta))
        e_u.append(mae(identify("U2_td", d, starts=12, seed=0).vector(names), theta))
    assert np.median(e_cl) > 1.3 * np.median(e_u)


def test_oldf_recovers_from_exact_describing_functions(clean):
    # OLDF's cost on the exact H_ot, H_ox at omega_t ∪ omega_d recovers the parameters;
    # with multi-loop FC data the interpolation error biases it (next test).
    plant, model, theta = reference_case("DI")
    data = clean["DI"]
    w = np.sort(np.concatenate([data.omega_t, data.omega_d]))
    h = np.rint(w * data.base_period / (2 * np.pi)).astype(int)
    rows = CostRows(kind=np.r_[np.full(w.size, 3), np.full(w.size, 4)], omega=np.r_[w, w],
                    y=np.r_[model.H_ot(w, theta), model.H_ox(w, theta)], a=np.zeros(2 * w.size, complex),
                    b=np.zeros(2 * w.size, complex), weight=np.ones(2 * w.size), harmonic=np.r_[h, h],
                    omega_base=2 * np.pi / data.base_period)
    r = multistart_nm(Cost(model, rows), model.spec.lower, model.spec.upper, starts=8, seed=1)
    assert mae(r.x, theta) < 0.1


def test_oldf_on_fc_data_is_biased_by_interpolation(clean):
    r = identify("OLDF", clean["DI"], starts=8, seed=1)
    theta = reference_case("DI")[2]
    # measured: MAE ~35 % with linear interpolation on the 10-sine forcing; the cost
    # cannot reach 0 because the FC DFs are not those of any model parameter set
    assert r.cost > 1e-4
    assert 1.0 < mae(r.vector(reference_case("DI")[1].names), theta) < 80.0
    assert r.extra["n_rows"] == 40


@pytest.mark.parametrize("method", ["CLDF_td", "OLDF", "U2_td", "U2_n"])
def test_two_forcing_methods_refuse_single_forcing_data(method):
    data = noiseless_data("SI", disturbance=False)
    with pytest.raises(DataError, match=f"{method} needs data with a disturbance forcing function"):
        identify(method, data, starts=2)


def test_single_forcing_methods_accept_single_forcing_data():
    data = noiseless_data("SI", disturbance=False)
    r = identify("U1_t", data, starts=4, seed=0, polish=True)
    assert r.cost < 1e-12


def test_same_seed_same_result_and_fields(noisy_di):
    a = identify("U2_td", noisy_di, starts=6, seed=4)
    b = identify("U2_td", noisy_di, starts=6, seed=4)
    assert isinstance(a, IdentificationResult)
    assert a.params == b.params and a.cost == b.cost
    assert a.method == "U2_td" and a.seed == 4 and a.data_used == "U at omega_t and omega_d"
    assert a.units["omega_nms"] == "rad/s" and a.units["tau_v"] == "s"
    assert a.nfev > 6 * 9 and a.wall_time > 0 and 0 < a.vaf < 100
    assert a.to_dict()["params"]["K_e"] == a.params["K_e"]


def test_fast_matches_reference_on_noisy_data(noisy_di):
    ref = identify("U2_td", noisy_di, starts=3, seed=9, implementation="reference", maxiter=400)
    fast = identify("U2_td", noisy_di, starts=3, seed=9, maxiter=400)
    assert ref.extra["backend"] == "numpy" and fast.extra["backend"] == "compiled"
    # same decisions; the two backends differ by rounding (~1e-14) only
    assert abs(ref.cost - fast.cost) <= 1e-8 * ref.cost
    np.testing.assert_allclose(fast.vector(list(ref.params)), ref.vector(list(ref.params)), rtol=1e-6)


def test_u_n_uses_remnant_frequencies_up_to_omega_max(noisy_di):
    full = build_rows("U2_n", noisy_di)
    wmax = max(noisy_di.omega_t.max(), noisy_di.omega_d.max())
    n_rem = int(np.sum(noisy_di.omega_n <= wmax))
    assert full.omega.size == noisy_di.omega_t.size + noisy_di.omega_d.size + n_rem
    low = build_rows("U1_n", noisy_di, omega_max=5.0)
    assert low.omega.size == noisy_di.omega_t.size + int(np.sum(noisy_di.omega_n <= 5.0))


def test_weights_options_and_errors(clean):
    rows = build_rows("U2_td", clean["DI"], weights="inverse_omega")
    np.testing.assert_allclose(rows.weight, 1.0 / rows.omega)
    with pytest.raises(ParameterError, match="weights has 3 entries; this method fits 20 rows"):
        build_rows("U2_td", clean["DI"], weights=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="weights='heavy' is not allowed"):
        build_rows("U2_td", clean["DI"], weights="heavy")
    with pytest.raises(DataError, match="at least one > 0"):
        build_rows("U1_t", clean["DI"], weights=np.zeros(10))
    # OLDF: the outer, extrapolated point of each set gets weight 0
    w = build_rows("OLDF", clean["DI"]).weight
    assert w.size == 40 and np.sum(w == 0) == 4


def test_bad_data_and_bounds_errors(clean):
    with pytest.raises(DataError, match=r"y\[1\] = \(nan\+0j\) at omega=.* is not finite"):
        CostRows(kind=np.zeros(2, int), omega=np.array([1.0, 2.0]), y=np.array([1.0, np.nan]) + 0j,
                 a=np.ones(2, complex), b=np.ones(2, complex), weight=np.ones(2))
    with pytest.raises(DataError, match="y has shape \\(3,\\), omega has \\(2,\\)"):
        CostRows(kind=np.zeros(2, int), omega=np.array([1.0, 2.0]), y=np.ones(3, complex),
                 a=np.ones(2, complex), b=np.ones(2, complex), weight=np.ones(2))
    with pytest.raises(ParameterError, match="tau_v=0.5 lies outside its bounds \\[0.1, 0.4\\]"):
        identify("U2_td", clean["DI"], x0={**reference_case("DI")[1].mapping(reference_case("DI")[2]),
                                            "tau_v": 0.5})
    with pytest.raises(ParameterError, match="lies outside its bounds \\[0.1, 0.2\\]"):
        identify("U2_td", clean["DI"], bounds={"tau_v": (0.1, 0.2)},
                 x0=reference_case("DI")[2])
    with pytest.raises(ParameterError, match="lower < upper"):
        identify("U2_td", clean["DI"], bounds={"tau_v": (0.3, 0.2)})
    with pytest.raises(ParameterError, match="NM method='U2' is not allowed"):
        identify("U2", clean["DI"])
