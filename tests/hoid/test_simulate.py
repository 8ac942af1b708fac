"""Time-domain vs frequency-domain simulation, remnant tuning and the step operator."""

import numpy as np
import pytest

from hoid.errors import ParameterError
from hoid.forcing import load_forcing
from hoid.models import double_integrator, single_integrator
from hoid.models.operator import PreviewModel, VanDerElModel
from hoid.models.remnant import RemnantSpec
from hoid.simulate import StepOperator, expected_remnant_gain, simulate_frequency, simulate_runs, simulate_time

SI = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.6, T_lf=0.15)
DI = dict(K_e=0.33, T_Le=1.27, tau_v=0.33, omega_nms=7.4, zeta_nms=0.13, K_f=0.95, tau_f=1.05, T_lf=1.15)
CASES = {"SI": (single_integrator(1.5), PreviewModel("SI"), SI), "DI": (double_integrator(5.0), PreviewModel("DI"), DI)}


@pytest.fixture(scope="module")
def forcing():
    return load_forcing("bentinck2020")


def _max_rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


@pytest.mark.parametrize("case", ["SI", "DI"])
def test_time_domain_matches_frequency_domain(case, forcing):
    plant, model, th = CASES[case]
    ft, fd = forcing.target(1), forcing.disturbance
    run = simulate_time(plant, model, th, ft, fd)
    got = run.to_frequency_data()
    exact = simulate_frequency(plant, model, th, ft, fd)
    for s in "td":
        for sig in ("x", "u", "e"):
            # issue requirement: < 1e-3; the first-order hold at 1 ms leaves ~(w h)^2/12
            assert _max_rel(got.coef(sig, s), exact.coef(sig, s)) < 1e-3, (s, sig)
    # noiseless: no power at the remnant bins (steady-state start, exact periodicity)
    assert np.max(np.abs(got.coef("u", "n"))) < 1e-4 * np.max(np.abs(got.coef("u", "t")))


def test_start_from_rest_transient_decays(forcing):
    plant, model, th = CASES["SI"]
    ft = forcing.target(2)
    exact = simulate_frequency(plant, model, th, ft)
    errs = [_max_rel(simulate_time(plant, model, th, ft, run_in=r, initial="rest").to_frequency_data().coef("x", "t"),
                     exact.coef("x", "t")) for r in (0.5, 8.0)]
    assert errs[1] < 1e-3 < errs[0]


def test_full_model_with_near_viewpoint(forcing):
    plant = single_integrator(1.5)
    m = VanDerElModel()
    th = dict(SI, T_Le=0.0, T_le=0.0, K_n=0.3, tau_n=0.2, T_ln=0.2)
    ft = forcing.target(1)
    got = simulate_time(plant, m, th, ft).to_frequency_data()
    exact = simulate_frequency(plant, m, th, ft)
    assert _max_rel(got.coef("x", "t"), exact.coef("x", "t")) < 1e-3


@pytest.mark.parametrize("case", ["SI", "DI"])
@pytest.mark.parametrize("nr", [0.25, 0.75])
def test_noise_ratio_tuning(case, nr, forcing):
    plant, model, th = CASES[case]
    run = simulate_time(plant, model, th, forcing.target(1), forcing.disturbance,
                        remnant=RemnantSpec(nr), seed=11)
    # the spectral estimate (the thesis' definition, with the analysis' cap at each
    # forcing bin's power) is solved for K_r to rounding (root finder at 1e-14): 1e-12
    assert run.noise_ratio == pytest.approx(nr, rel=1e-12)
    # the true ratio of the remnant-driven part differs from the estimate by the
    # interpolation at the 20 forcing bins and the cross term; measured 1.0 % (SI) and
    # 0.9–1.7 % (DI) at this seed — a regression tripwire at 5 %
    assert run.noise_ratio_exact == pytest.approx(nr, rel=0.05)
    # remnant enters the loop: e = f_t - x holds, n is non-zero
    np.testing.assert_allclose(run.e, run.f_t - run.x, atol=1e-12)
    assert np.std(run.n) > 0


def test_expected_remnant_gain_is_consistent(forcing):
    # the per-run tuned K_r scatter around the analytical expectation (lag 0.2 s: many
    # independent remnant bins, so runs are close); tolerance 25 %
    plant, model, th = CASES["SI"]
    ks = [simulate_time(plant, model, th, forcing.target(r), forcing.disturbance, remnant=RemnantSpec(0.3),
                        seed=r, oversample=1).K_r for r in range(1, 4)]
    K = expected_remnant_gain(plant, model, th, forcing.target(1), forcing.disturbance, noise_ratio=0.3,
                              T_lr=0.2, fs=100.0)
    assert np.median(ks) == pytest.approx(K, rel=0.25)


def test_simulate_runs_averages_five_realisations(forcing):
    plant, model, th = CASES["SI"]
    data = simulate_runs(plant, model, th, forcing.targets, forcing.disturbance, omega_max=20.0)
    exact = simulate_frequency(plant, model, th, forcing.target(1), forcing.disturbance)
    assert data.n_runs == 5
    assert _max_rel(data.H_cl_t, exact.H_cl_t) < 1e-3
    assert data.omega_n.max() <= 20.0


def test_step_operator_obeys_the_operator_model(forcing):
    # Drive a ZOH plant with the step operator as the experiment does; at the sample
    # instants the logged u must satisfy U = H_ot F_t - H_ox X (tolerance 1e-2: the
    # first-order hold at 100 Hz ((w T)^2/12 ~ 1e-3 at 10 rad/s) plus the start from rest)
    from hoid.frequency.data import from_time_signals

    plant, model, th = CASES["SI"]
    fs = 100.0
    ft = forcing.target(1)
    op = StepOperator(plant, model, th, fs=fs)
    assert op.preview_needed == pytest.approx(0.6)
    zd = plant.zoh(1 / fs)
    s = np.zeros(zd.n_states)
    n = int(128 * fs)
    t = np.arange(n) / fs
    X, U = np.zeros(n), np.zeros(n)
    ahead = np.arange(int(2 * fs) + 1) / fs
    for k in range(n):
        X[k] = float(zd.C[0] @ s)
        U[k] = op.step(ft.signal(t[k] - 8 + ahead), X[k])
        s = zd.A @ s + zd.B[:, 0] * U[k]
    w = slice(800, 800 + 12000)
    f = ft.signal(t[w] - 8)
    d = from_time_signals({"f_t": f, "f_d": 0 * f, "u": U[w], "x": X[w], "e": f - X[w]}, fs=fs,
                          base_period=120.0, k_t=ft.harmonics, plant=plant)
    om = d.omega_t
    pred = model.H_ot(om, th) * d.coef("f_t", "t") - model.H_ox(om, th) * d.coef("x", "t")
    assert _max_rel(pred, d.coef("u", "t")) < 1e-2
    with pytest.raises(ParameterError, match="does not reach"):
        op.step(np.zeros(10), 0.0)


def test_argument_errors(forcing):
    plant, model, th = CASES["SI"]
    with pytest.raises(ParameterError, match="not an integer number of samples"):
        simulate_time(plant, model, th, forcing.target(1), fs=100.003)
    with pytest.raises(ParameterError, match="noise_ratio=1.2"):
        RemnantSpec(1.2)
    with pytest.raises(ParameterError, match="initial='warm'"):
        simulate_time(plant, model, th, forcing.target(1), initial="warm")


def test_loop_kernel_matches_the_matrix_recursion():
    # the compiled kernel takes the known inputs' terms out of the loop; it must run the
    # same recursion as the plain matrix statement (differences: summation order only)
    from hoid.models.statespace import foh
    from hoid.simulate._loop import _delay_split, _kernel_matrix_py, _loop_system, _run_loop

    plant, model, th = CASES["DI"]
    p = model.full_parameters(th)
    h = 1e-3
    rng = np.random.default_rng(3)
    r_f, f_d, n = (rng.standard_normal(4000) for _ in range(3))
    u, x = _run_loop(plant, p, h, r_f, None, f_d, n)
    A, B, C, D = _loop_system(plant, p)
    dss = foh(A, B, C, D, h)
    d_int, frac = _delay_split(p["tau_v"], h)
    W = np.zeros((4000, 5))
    W[:, 0], W[:, 2], W[:, 3] = r_f, f_d, n
    Y = _kernel_matrix_py(dss.A, dss.B, dss.B1, dss.C, dss.D, W, d_int, frac, np.zeros(A.shape[0]),
                          np.zeros(d_int + 2))
    scale = np.max(np.abs(Y[:, 1]))
    np.testing.assert_allclose(x, Y[:, 1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(u, W[:, 4], rtol=0, atol=1e-12 * np.max(np.abs(W[:, 4])))


def test_forced_part_is_reused_and_runs_stay_independent(forcing):
    # the noiseless part is simulated once per loop and forcing; runs with different
    # remnant seeds share it, and a caller changing one run's arrays changes no other
    plant, model, th = CASES["SI"]
    ft = forcing.target(2)
    a = simulate_time(plant, model, th, ft, remnant=RemnantSpec(0.3), seed=1)
    b = simulate_time(plant, model, th, ft, remnant=RemnantSpec(0.3), seed=2)
    c = simulate_time(plant, model, th, ft, remnant=RemnantSpec(0.3), seed=1)
    np.testing.assert_array_equal(a.u, c.u)
    assert not np.array_equal(a.u, b.u)
    np.testing.assert_allclose(a.u - a.u_n, b.u - b.u_n, rtol=0, atol=1e-12)
    quiet = simulate_time(plant, model, th, ft)
    quiet.u[:] = 0.0
    quiet.f_t[:] = 0.0
    again = simulate_time(plant, model, th, ft)
    assert np.max(np.abs(again.u)) > 0.1 and np.max(np.abs(again.f_t)) > 0.1
