"""Preview-model SSID: fast search vs the plain float64 reference (Paper I Eqs. 5–18)."""

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.forcing import load_forcing
from hoid.identify.registry import get_method
from hoid.models.operator import PreviewModel
from hoid.models.plants import double_integrator, gain, single_integrator
from hoid.simulate import simulate_frequency
from hoid.ssid.pool import CandidatePool
from hoid.ssid.reference import entry_costs, reference_search
from hoid.ssid.search import search_pool

OMEGA = load_forcing("bentinck2020").targets[0].omega     # Paper I/II: N_f = 10 sines


def _hcl(plant, kind, p, display="preview"):
    """Closed-loop X/F_t written out by hand (Paper I Eq. 2), independent of the kernels."""
    s = 1j * OMEGA
    w, z = p["omega_nms"], p["zeta_nms"]
    eq = {"SI": p["K_e"], "DI": p["K_e"] * (1 + p.get("T_Le", 0) * s),
          "gain": p["K_e"] / (1 + p.get("T_le", 1) * s)}[kind]
    Hoe = eq * w * w / (s * s + 2 * z * w * s + w * w) * np.exp(-s * p["tau_v"])
    Hop = p["K_f"] / (1 + p["T_lf"] * s) * np.exp(s * p["tau_f"]) if display == "preview" else p["K_f"]
    L = plant.freqresp(OMEGA) * Hoe
    return Hop * L / (1 + L)


def _noisy(H, level, seed):
    rng = np.random.default_rng(seed)
    return H * (1 + level * (rng.standard_normal(H.size) + 1j * rng.standard_normal(H.size)))


CASES = [
    ("SI", single_integrator(1.5), {}, dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13,
                                            K_f=1.0, tau_f=0.6, T_lf=0.15)),
    ("DI", double_integrator(5.0), {}, dict(K_e=0.33, T_Le=1.27, tau_v=0.33, omega_nms=7.4,
                                            zeta_nms=0.13, K_f=0.95, tau_f=1.05, T_lf=1.15)),
    ("gain", gain(2.0), {"T_le": (0.05, 1.0)},
     dict(K_e=0.8, T_le=0.3, tau_v=0.25, omega_nms=10.0, zeta_nms=0.3, K_f=1.0, tau_f=0.5, T_lf=0.3)),
]


@pytest.mark.parametrize("algorithm", ["bound-first", "group-bound", "baseline"])
@pytest.mark.parametrize("kind,plant,lim,true", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("dtype,alpha_pos,pm", [("float64", False, 0.0), ("float32", True, 0.2)])
def test_small_pool_matches_bruteforce_reference(kind, plant, lim, true, dtype, alpha_pos, pm, algorithm):
    steps = {"T_le": 4} if kind == "gain" else {}
    pool = CandidatePool.from_density(kind, 2, limits=lim,
                                      initial_steps={"T_le": 2} if kind == "gain" else None)
    assert all(len(v) > 1 for v in pool.grids.values()), steps
    H = _noisy(_hcl(plant, kind, true), 0.15, 1)
    res = search_pool(OMEGA, H, plant, pool, dtype=dtype, alpha_pos=alpha_pos, phase_margin=pm,
                      progress=False, chunk=97, algorithm=algorithm)   # odd chunk: many chunk boundaries
    ref = reference_search(OMEGA, H, plant, pool, alpha_pos=alpha_pos, phase_margin=pm)
    if algorithm == "baseline":
        assert res["stable_entries"] == ref["stable_entries"]
    else:   # entries bounded away are never stability-tested
        assert 0 < res["stable_entries"] <= min(res["tested_entries"], ref["stable_entries"])
    assert (res["best"]["entry"], res["best"]["psi_index"]) == (ref["entry"], ref["psi_index"])
    # same float64 formula for the winner -> identical up to summation order
    assert res["best"]["cost"] == pytest.approx(ref["cost"], rel=1e-12)
    # the k-best list is the reference's order of the per-entry minima
    per_entry = np.sort(ref["Q"].min(axis=1))[:5]
    got = [e["cost"] for e in res["k_best"][:5]]
    np.testing.assert_allclose(got, per_entry, rtol=1e-10)


def test_pursuit_single_quadratic_solve_matches_reference():
    plant = single_integrator(1.5)
    true = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=0.9)
    pool = CandidatePool.from_density("SI", 3, display="pursuit")
    assert pool.n_psi == 1 and "T_lf" not in pool.grids
    H = _noisy(_hcl(plant, "SI", true, "pursuit"), 0.1, 2)
    res = search_pool(OMEGA, H, plant, pool, progress=False)
    ref = reference_search(OMEGA, H, plant, pool)
    assert res["best"]["entry"] == ref["entry"]
    assert res["best"]["cost"] == pytest.approx(ref["cost"], rel=1e-12)


def test_closed_form_equals_bruteforce_least_squares():
    """α and Q of Eqs. 16–17 (as corrected) equal a direct least-squares fit of α."""
    plant = double_integrator(5.0)
    rng = np.random.default_rng(5)
    H = _noisy(_hcl(plant, "DI", CASES[1][3]), 0.3, 3)
    p = dict(K_e=0.4, T_Le=1.1, tau_v=0.3, omega_nms=8.0, zeta_nms=0.3, T_lf=0.9)
    psi = rng.uniform(0.3, 2.0, 4)
    Q, A = entry_costs(OMEGA, H, plant, "DI", "preview", p, psi)
    for j, ps in enumerate(psi):
        g = _hcl(plant, "DI", dict(p, K_f=1.0, tau_f=ps)) / (1.0 / p["T_lf"])   # H_cl per unit α
        Amat = np.concatenate([g.real, g.imag])[:, None]
        b = np.concatenate([H.real, H.imag])
        alpha, *_ = np.linalg.lstsq(Amat, b, rcond=None)
        resid = np.sum(np.abs(alpha[0] * g - H) ** 2)
        assert A[0, j] == pytest.approx(alpha[0], rel=1e-10)
        assert Q[0, j] == pytest.approx(resid, rel=1e-9, abs=1e-14)


def test_noiseless_si_true_parameters_on_grid_are_recovered_exactly():
    plant = single_integrator(1.5)
    pool = CandidatePool.from_density("SI", 3)
    pick = {"K_e": 7, "tau_v": 4, "omega_nms": 8, "zeta_nms": 1, "T_lf": 2, "tau_f": 3}
    true = {k: float(pool.grids[k][i]) for k, i in pick.items()}
    true["K_f"] = 1.3
    model = PreviewModel("SI", "preview")
    data = simulate_frequency(plant, model, model.vector(true), load_forcing("bentinck2020").targets[0],
                              meta={"preview_time": 2.0})
    res = get_method("SSID")(data, pool=pool, progress=False)
    assert res.cost < 1e-20 * np.sum(np.abs(data.H_cl_t) ** 2)
    # exact model on noiseless data: U is reproduced exactly (Paper II Eq. 15)
    assert res.vaf == pytest.approx(100.0, abs=1e-6)
    for k, v in true.items():
        assert res.params[k] == pytest.approx(v, rel=1e-9), k
    assert res.extra["entries"] == pool.n_entries
    assert 0 < res.extra["stable_entries"] <= pool.n_entries
    assert {"stability_s", "cost_s", "k_best"} <= set(res.extra)


def test_parallel_serial_and_chunking_agree():
    plant, kind, true = double_integrator(5.0), "DI", CASES[1][3]
    pool = CandidatePool.from_density(kind, 2)
    H = _noisy(_hcl(plant, kind, true), 0.2, 4)
    for alg in ("bound-first", "baseline"):
        outs = [search_pool(OMEGA, H, plant, pool, parallel=par, chunk=ch, progress=False, algorithm=alg)
                for par, ch in ((True, None), (False, None), (True, 7), (False, 1000))]
        # the bound-first search tests stability only where its running threshold lets an
        # entry through, so its stable count depends on the chunking; its answer does not
        keys = [(o["best"]["entry"], o["best"]["psi_index"], o["best"]["cost"],
                 o["stable_entries"] if alg == "baseline" else 0) for o in outs]
        assert len(set(keys)) == 1, keys


def test_bad_input_messages():
    plant = single_integrator(1.5)
    pool = CandidatePool.from_density("SI", 1)
    with pytest.raises(DataError, match="equal length"):
        search_pool(OMEGA, np.ones(3, complex), plant, pool)
    with pytest.raises(ParameterError, match="dtype="):
        search_pool(OMEGA, np.ones(OMEGA.size, complex), plant, pool, dtype="float16")
    with pytest.raises(ParameterError, match="pool is for plant kind 'SI'"):
        from hoid.ssid.method import identify_arrays
        identify_arrays(OMEGA, np.ones(OMEGA.size, complex), double_integrator(5.0), pool=pool)


def test_alpha_positive_filter_changes_the_answer_when_it_must():
    """Data with the sign flipped: the unconstrained optimum is the true entry with
    α = −K_f·ω_lf < 0; with the α > 0 filter every reported α is positive."""
    plant = single_integrator(1.5)
    pool = CandidatePool.from_density("SI", 2)
    true = dict(pool.entry(777), K_f=1.0, tau_f=float(pool.psi[2]))
    H = -_hcl(plant, "SI", true)
    free = search_pool(OMEGA, H, plant, pool, progress=False)
    assert free["best"]["entry"] == 777 and free["best"]["alpha"] < 0
    assert free["best"]["cost"] < 1e-20
    pos = search_pool(OMEGA, H, plant, pool, alpha_pos=True, progress=False)
    ref = reference_search(OMEGA, H, plant, pool, alpha_pos=True)
    assert pos["best"]["entry"] == ref["entry"] != 777
    assert all(e["alpha"] > 0 for e in pos["k_best"])
    assert pos["best"]["cost"] > 1e-3 * np.sum(np.abs(H) ** 2)


def test_phase_margin_shrinks_the_pool_and_is_respected():
    from hoid.ssid.stability import stability_margins

    plant = double_integrator(5.0)
    pool = CandidatePool.from_density("DI", 2)
    H = _noisy(_hcl(plant, "DI", CASES[1][3]), 0.1, 8)
    n0 = search_pool(OMEGA, H, plant, pool, progress=False, algorithm="baseline")["stable_entries"]
    res = search_pool(OMEGA, H, plant, pool, phase_margin=np.deg2rad(30), progress=False,
                      algorithm="baseline")
    assert 0 < res["stable_entries"] < n0
    bf = search_pool(OMEGA, H, plant, pool, phase_margin=np.deg2rad(30), progress=False)
    assert (bf["best"]["entry"], bf["best"]["psi_index"]) == (res["best"]["entry"], res["best"]["psi_index"])
    for e in res["k_best"]:
        fb = {k: e[k] for k in ("K_e", "T_Le", "tau_v", "omega_nms", "zeta_nms")}
        assert stability_margins(plant, "DI", fb) >= np.deg2rad(30)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bound_first_search_is_the_bruteforce_argmin_on_random_sub_pools(seed):
    """Random sub-pools of the full Paper II Table III pool (random values of every grid,
    sizes that put the seeding sub-pool scan and the τ_f node intervals to work), noisy
    DI data: the bound-first search returns exactly the float64 brute-force argmin."""
    rng = np.random.default_rng(seed)
    full = CandidatePool.from_steps("DI")
    sizes = {"K_e": 9, "T_Le": 6, "tau_v": 8, "omega_nms": 6, "zeta_nms": 5, "T_lf": 5, "tau_f": 36}
    pool = full.subset(**{n: np.sort(rng.choice(len(full.grids[n]), k, replace=False))
                          for n, k in sizes.items()})
    H = _noisy(_hcl(double_integrator(5.0), "DI", CASES[1][3]), 0.05 + 0.1 * seed, 20 + seed)
    res = search_pool(OMEGA, H, double_integrator(5.0), pool, progress=False, chunk=61)
    ref = reference_search(OMEGA, H, double_integrator(5.0), pool)
    assert (res["best"]["entry"], res["best"]["psi_index"]) == (ref["entry"], ref["psi_index"])
    assert res["best"]["cost"] == pytest.approx(ref["cost"], rel=1e-12)
    assert res["algorithm"] == "bound-first"
    # the partial-frequency bounds did the skipping, on frequencies in their own order
    assert res["partial_skipped_feedback_entries"] > 0 and res["group_skipped_feedback_entries"] == 0
    assert sorted(res["freq_order"]) == list(range(OMEGA.size))


def test_seeded_threshold_keeps_the_argmin():
    """A pool large enough for the seeding sub-pool scan (>= 200 000 feedback entries)."""
    import hoid.ssid.search as S

    pool = CandidatePool.from_steps("DI", {"K_e": 24, "T_Le": 12, "tau_v": 12, "omega_nms": 12,
                                           "zeta_nms": 12, "T_lf": 4, "tau_f": 12})
    assert pool.n_feedback >= S._SEED_MIN_FEEDBACK
    H = _noisy(_hcl(double_integrator(5.0), "DI", CASES[1][3]), 0.2, 3)
    bf = search_pool(OMEGA, H, double_integrator(5.0), pool, progress=False)
    base = search_pool(OMEGA, H, double_integrator(5.0), pool, progress=False, algorithm="baseline")
    assert np.isfinite(bf["seed_threshold"]) and bf["seed_threshold"] >= bf["best"]["cost"]
    assert (bf["best"]["entry"], bf["best"]["psi_index"]) == (base["best"]["entry"], base["best"]["psi_index"])
    assert bf["best"]["cost"] == base["best"]["cost"]
    assert [e["entry"] for e in bf["k_best"]] == [e["entry"] for e in base["k_best"]]


def _top_k_reference(ref, k):
    """The k best entries of the brute force (per-entry minimum over τ_f), best first."""
    q = ref["Q"].min(axis=1)
    order = np.lexsort((np.arange(q.size), q))[:k]
    return order, q[order]


@pytest.mark.parametrize("noise,seed", [(0.3, 11), (0.6, 12)])
def test_partial_bounds_at_the_exact_k_th_best_keep_every_entry_below_it(noise, seed):
    """Noisy DI data, the threshold seeded with the brute force's exact K-th best entry
    cost: every partial bound of an entry that beats it lies below it (by up to the
    rounding the screen tolerance covers), so the scan still returns exactly the
    brute force's K best entries — none skipped, none changed."""
    import hoid.ssid.search as S

    plant = double_integrator(5.0)
    rng = np.random.default_rng(seed)
    full = CandidatePool.from_steps("DI")
    sizes = {"K_e": 10, "T_Le": 6, "tau_v": 10, "omega_nms": 6, "zeta_nms": 4, "T_lf": 6, "tau_f": 12}
    pool = full.subset(**{n: np.sort(rng.choice(len(full.grids[n]), k, replace=False))
                          for n, k in sizes.items()})
    H = _noisy(_hcl(plant, "DI", CASES[1][3]), noise, seed)
    ref = reference_search(OMEGA, H, plant, pool)
    k = 16
    top, q_top = _top_k_reference(ref, k)
    t = S.build_tables(OMEGA, H, plant, pool)
    t.seed_threshold = float(q_top[-1])               # tight: the exact K-th best
    out = S.scan_range(t, 0, t.n_combos, k, chunk=53, parallel=False, progress=False)
    assert out.extra["partial_skipped_feedback_entries"] > 0
    assert list(out.top_idx) == list(top)
    np.testing.assert_allclose(out.top_q, q_top, rtol=1e-9)  # screened vs float64 reference


def test_frequency_order_changes_only_the_speed():
    """The bound-first search in the tables' chosen frequency order and in the data's
    own order: the same k best entries and costs (refined in float64 from the data)."""
    import hoid.ssid.search as S

    plant = double_integrator(5.0)
    pool = CandidatePool.from_density("DI", 2)
    H = _noisy(_hcl(plant, "DI", CASES[1][3]), 0.4, 5)
    t = S.build_tables(OMEGA, H, plant, pool)
    assert not np.array_equal(t.freq_order, np.arange(OMEGA.size))   # an order was chosen
    np.testing.assert_allclose(t.omega, OMEGA[t.freq_order], rtol=0)
    runs = []
    for order in (t.freq_order, np.arange(OMEGA.size)):
        tt = S.build_tables(OMEGA, H, plant, pool, freq_order=order)
        out = S.scan_range(tt, 0, tt.n_combos, 16, parallel=False, progress=False)
        best, kbest, _, _ = S.finish(OMEGA, H, plant, pool, tt, out, 16, alpha_pos=False)
        runs.append([(e["entry"], e["psi_index"], e["cost"]) for e in kbest])
    assert runs[0] == runs[1]
    with pytest.raises(ParameterError, match="permutation"):
        S.build_tables(OMEGA, H, plant, pool, freq_order=np.zeros(OMEGA.size, int))


def test_stability_cache_holds_the_stability_of_every_tau_v_it_marks():
    """The bound-first search keeps, per rational combo it tested, the stability of every
    τ_v; a second search of the same pool reads it.  Every kept bit equals the Nyquist
    test of the reference (hoid.ssid.stability.closed_loop_stable), and both searches
    return the brute-force argmin."""
    import hoid.ssid.search as S
    from hoid.ssid.kernel_fused import CACHED
    from hoid.ssid.pool import FEEDBACK_NAMES
    from hoid.ssid.stability import closed_loop_stable

    plant = double_integrator(5.0)
    pool = CandidatePool.from_steps("DI", {"K_e": 9, "T_Le": 5, "tau_v": 7, "omega_nms": 6,
                                           "zeta_nms": 5, "T_lf": 3, "tau_f": 6})
    H = _noisy(_hcl(plant, "DI", CASES[1][3]), 0.2, 9)
    ref = reference_search(OMEGA, H, plant, pool)
    S._stability_caches.clear()
    first = search_pool(OMEGA, H, plant, pool, progress=False, parallel=False)
    (cache,) = S._stability_caches.values()
    known = cache != 0
    assert 0 < known.sum() < cache.size
    second = search_pool(OMEGA, H, plant, pool, progress=False)
    for res in (first, second):
        assert (res["best"]["entry"], res["best"]["psi_index"]) == (ref["entry"], ref["psi_index"])
    # the reference's stability of every feedback entry, as (combo, τ_v)
    names = FEEDBACK_NAMES["DI"]
    mesh = np.meshgrid(*[pool.grids[n] for n in names], indexing="ij")
    stable = closed_loop_stable(plant, "DI", {n: m.ravel() for n, m in zip(names, mesh)})
    stable = np.moveaxis(stable.reshape(pool.feedback_shape), 2, -1).reshape(-1, len(pool.grids["tau_v"]))
    bits = (cache[known, None] >> np.arange(len(pool.grids["tau_v"]))) & 1
    assert np.all(cache[known] & CACHED)
    np.testing.assert_array_equal(bits.astype(bool), stable[known])
