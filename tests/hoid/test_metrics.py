"""Metrics (Paper II Eqs. 10–15) and crossover/phase margin: hand-derived known answers."""

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.frequency.spread import df_spread
from hoid.metrics import crossover, eps_cl, eps_ol, mae, vaf


def test_mae_known_answer():
    # |1.1-1|/1 = 10 %, |0.15-0.2|/0.2 = 25 %  -> mean 17.5 %
    assert mae([1.1, 0.15], [1.0, 0.2]) == pytest.approx(17.5, rel=1e-12)
    assert mae({"a": 2.0, "b": 1.0}, {"a": 1.0, "b": 1.0}) == pytest.approx(50.0)
    with pytest.raises(ParameterError, match="true parameter b is 0"):
        mae({"a": 1.0, "b": 1.0}, {"a": 1.0, "b": 0.0})
    with pytest.raises(ParameterError, match="estimate has 1 parameters, true 2"):
        mae([1.0], [1.0, 2.0])


def test_vaf_known_answers():
    y = np.array([1.0, -1.0, 2.0, -2.0])
    # modelled = 0.5·y: residual variance 0.25·var(y) -> VAF 75 %
    assert vaf(y, 0.5 * y) == pytest.approx(75.0)
    # an offset is not variance: VAF 100 %
    assert vaf(y, y + 3.0) == pytest.approx(100.0)
    U = np.array([1 + 1j, 2 - 1j])
    # complex coefficients: 1 - |0.1U|²/|U|² = 99 %
    assert vaf(U, 0.9 * U) == pytest.approx(99.0)
    with pytest.raises(DataError, match="shape"):
        vaf(U, U[:1])
    with pytest.raises(DataError, match="NaN"):
        vaf(np.array([1.0, np.nan]), np.array([1.0, 2.0]))


def test_eps_ol_and_eps_cl_are_squared_magnitudes():
    a = np.array([1 + 1j, 2.0])
    b = np.array([1.0, 2 + 2j])
    # |1j|² + |−2j|² = 5 per pair
    assert eps_cl(a, b) == pytest.approx(5.0)
    assert eps_ol(a, b, b, a) == pytest.approx(10.0)
    with pytest.raises(DataError, match="shapes differ"):
        eps_cl(a, b[:1])


def test_df_spread_hand_derived():
    H = np.array([[1.0, 2.0], [3.0, 2.0 + 2j]])
    # column 0: mean 2, deviations ±1 -> sigma = sqrt((1 + 1)/2) = 1
    # column 1: mean 2 + 1j, deviations ∓1j -> sigma = 1
    sigma, mean = df_spread(H)
    np.testing.assert_allclose(sigma, [1.0, 1.0])
    assert mean == pytest.approx(1.0)
    # weights rho = (1, 0): only the first run counts -> sigma = sqrt(1/2)
    sigma_w, _ = df_spread(H, rho=[1.0, 0.0])
    np.testing.assert_allclose(sigma_w, np.sqrt(0.5))
    with pytest.raises(DataError, match="N_runs >= 2"):
        df_spread(H[:1])


def test_crossover_of_integrator_with_delay():
    K, tau = 2.0, 0.2
    w = np.geomspace(0.1, 100, 400)
    # |K/(jω)| = 1 at ω = K exactly; phase −90° − ωτ -> PM = 90° − Kτ·180/π
    c = crossover(w, lambda w: K / (1j * w) * np.exp(-1j * w * tau))
    assert c.found
    assert c.omega_c == pytest.approx(K, rel=1e-9)  # log-log magnitude is linear: exact
    assert c.phase_margin == pytest.approx(90 - K * tau * 180 / np.pi, abs=1e-3)
    # from an array (coarser grid): linear interpolation in log ω
    arr = K / (1j * w) * np.exp(-1j * w * tau)
    c2 = crossover(w, arr)
    assert c2.omega_c == pytest.approx(K, rel=1e-9)
    assert c2.phase_margin == pytest.approx(90 - K * tau * 180 / np.pi, abs=0.05)


def test_crossover_double_integrator_branch_and_no_crossing():
    w = np.geomspace(0.05, 50, 600)
    # DI with lead: phase starts at −180° (not +180°); K/ω² (1+jω) crosses where
    # K² (1+ω²) = ω⁴, solved by hand for K = 1: ω² = (1+√5)/2
    c = crossover(w, lambda w: 1.0 / (1j * w) ** 2 * (1 + 1j * w))
    assert c.omega_c == pytest.approx(np.sqrt((1 + np.sqrt(5)) / 2), rel=1e-4)
    assert c.phase_margin == pytest.approx(np.degrees(np.arctan(c.omega_c)), abs=0.01)
    none = crossover(w, 0.001 / (1j * w + 100.0))
    assert not none.found and np.isnan(none.omega_c)
    with pytest.raises(DataError, match="strictly increasing"):
        crossover(w[::-1], np.ones(w.size, complex))


def test_fitted_crossover_of_the_reference_loops():
    from hoid.metrics import fitted_crossover
    from hoid.nm.scenarios import reference_case

    plant, model, theta = reference_case("SI")
    c = fitted_crossover(plant, model, theta, loop="disturbance")
    # by hand: |H_ox H_ce| ≈ K_e·1.5/ω (H_nms ≈ 1 well below 13 rad/s) -> ω_c ≈ 1.875;
    # the NMS peak (ζ = 0.13) lifts the magnitude a little, so ω_c is slightly higher
    assert 1.8 < c.omega_c < 2.1 and c.found
    # PM ≈ 90° − ω_c·τ_v·180/π minus the small NMS phase lag
    assert 55.0 < c.phase_margin < 90 - 1.8 * 0.23 * 180 / np.pi
    with pytest.raises(ParameterError, match="loop='x'"):
        fitted_crossover(plant, model, theta, loop="x")


def test_frequency_response_keeps_omega_and_values_together():
    from hoid.frequency.response import FrequencyResponse

    w = np.geomspace(0.1, 30.0, 400)
    K, tau = 3.0, 0.25
    L = FrequencyResponse.from_function(lambda w: K / (1j * w) * np.exp(-1j * w * tau), w, "L")
    m = L.margins()
    # crossover model: |L| = 1 at ω = K, margin 90° − ω_c τ; points interpolated in log ω
    # with 400 points over 2.5 decades (spacing 1.5 %): within 1e-4 relative / 0.01°
    assert m.omega_c == pytest.approx(K, rel=1e-4)
    assert m.phase_margin == pytest.approx(90.0 - np.degrees(K * tau), abs=0.01)
    # an independent oracle on a rational loop: python-control's margin of
    # K/(s (1 + 0.1 s)(1 + 0.05 s)) (ω_c 2.8557 rad/s, φ_m 65.936°); same grid, so the
    # same interpolation bound (measured 4e-6 relative, 4e-4°)
    import control  # a dev dependency (pyproject.toml)

    sys3 = control.tf([K], [0.1 * 0.05, 0.1 + 0.05, 1.0, 0.0])
    _, pm, _, wcp = control.margin(sys3)
    m3 = FrequencyResponse.from_function(lambda w: sys3(1j * w), w, "L3").margins()
    assert m3.omega_c == pytest.approx(wcp, rel=1e-4)
    assert m3.phase_margin == pytest.approx(pm, abs=0.01)
    # phase crossover where ωτ + 90° = 180°, ω = π/(2τ); gain margin 1/|L| there = ω/K
    w_pc = np.pi / (2 * tau)
    assert m.omega_pc == pytest.approx(w_pc, rel=1e-4)
    assert m.gain_margin == pytest.approx(w_pc / K, rel=1e-4)
    # series connection and selection keep the grid
    P = FrequencyResponse.from_function(lambda w: 1.0 / (1j * w), w, "P")
    LP = L.series(P)
    np.testing.assert_allclose(LP.H, L.H * P.H, rtol=0)
    assert np.all(np.diff(LP.phase_deg) < 0)  # unwrapped: monotone phase of K e^{-jωτ}/(jω)²
    sub = L.select(w > 1.0)
    assert len(sub) == int(np.sum(w > 1.0)) and sub.omega[0] > 1.0
    assert not L.H.flags.writeable
    with pytest.raises(DataError, match="same frequencies"):
        L.series(FrequencyResponse(w * 2, L.H))
    with pytest.raises(DataError, match="strictly increasing"):
        FrequencyResponse(w[::-1], L.H)
    with pytest.raises(DataError, match="values per row for 400 frequencies"):
        FrequencyResponse(w, L.H[:-1])
    frame = L.to_frame()
    assert list(frame.columns) == ["omega", "real", "imag", "mag_db", "phase_deg"]
