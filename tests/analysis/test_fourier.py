"""Fourier coefficients of run samples and the phase-corrected run average."""

from __future__ import annotations

import numpy as np
import pytest

from hoid.frequency.describing import closed_loop_dfs
from analysis.fourier import average_condition, measurement_window, run_frequency_data, target_phase_offset
from hoid.errors import DataError
from hoid.models.loop import responses
from tests.analysis.conftest import multisine

FS, RUN_IN, T = 100.0, 8.0, 120.0


def _t():
    return np.arange(int((RUN_IN + T) * FS)) / FS


def test_coefficients_of_a_multisine_are_exact(case, forcing):
    plant = case[0]
    ft = forcing.target(2)
    fd = forcing.disturbance
    t = _t()
    sig = {"f_t": multisine(t, ft.harmonics, ft.amplitudes, ft.phases, T) + 0.3,  # offset: DC only
           "f_d": multisine(t, fd.harmonics, fd.amplitudes, fd.phases, T)}
    sig.update(u=sig["f_d"] * 2.0, x=-sig["f_t"], e=2 * sig["f_t"])
    data = run_frequency_data(sig, fs=FS, run_in=RUN_IN, base_period=T, k_t=ft.harmonics,
                              k_d=fd.harmonics, plant=plant)
    # A sin(ω t + φ) seen from t = run_in: A exp(j(φ + ω run_in − π/2)); exact up to rounding
    for coef, ms in ((data.coef("f_t", "t"), ft), (data.coef("f_d", "d"), fd)):
        w = 2 * np.pi * ms.harmonics / T
        expect = ms.amplitudes * np.exp(1j * (ms.phases + w * RUN_IN - np.pi / 2))
        np.testing.assert_allclose(coef, expect, rtol=0, atol=1e-12)
    # no leakage: a whole number of periods in the window
    assert np.max(np.abs(data.coef("f_t", "n"))) < 1e-12
    assert np.max(np.abs(data.coef("f_t", "d"))) < 1e-12
    np.testing.assert_allclose(data.coef("u", "d"), 2 * data.coef("f_d", "d"), atol=1e-12)
    assert target_phase_offset(data, ft.phases, RUN_IN) < 1e-9
    # the declared phases of another realisation do not match
    assert target_phase_offset(data, forcing.target(3).phases, RUN_IN) > 0.1


def _steady_state_run(plant, model, theta, ft, fd, t):
    """Exact periodic steady state of the loop as sums of sines (no simulation error)."""
    out = {"f_t": multisine(t, ft.harmonics, ft.amplitudes, ft.phases, T)}
    out["f_d"] = multisine(t, fd.harmonics, fd.amplitudes, fd.phases, T)
    x = np.zeros_like(t)
    u = np.zeros_like(t)
    for ms, which in ((ft, "t"), (fd, "d")):
        w = 2 * np.pi * ms.harmonics / T
        r = responses(plant, model, theta, w)
        Hx, Hu = (r.H_cl_t, r.H_u_t) if which == "t" else (r.H_cl_d, r.H_u_d)
        x += multisine(t, ms.harmonics, ms.amplitudes * np.abs(Hx), ms.phases + np.angle(Hx), T)
        u += multisine(t, ms.harmonics, ms.amplitudes * np.abs(Hu), ms.phases + np.angle(Hu), T)
    out.update(x=x, u=u, e=out["f_t"] - x)
    return out


def test_phase_corrected_average_leaves_noiseless_data_unchanged(case, forcing):
    plant, model, theta = case
    t = _t()
    singles = []
    for r in range(1, 6):
        sig = _steady_state_run(plant, model, theta, forcing.target(r), forcing.disturbance, t)
        singles.append(run_frequency_data(sig, fs=FS, run_in=RUN_IN, base_period=T,
                                          k_t=forcing.target(r).harmonics, k_d=forcing.disturbance.harmonics,
                                          plant=plant))
    avg = average_condition(singles)
    assert avg.n_runs == 5
    # the five realisations really differ (so a plain complex mean would not be unchanged) ...
    raw = np.array([s.coef("u", "t") for s in singles])
    assert np.abs(raw.mean(axis=0)).min() < 0.9 * np.abs(raw[0]).min()
    # ... but after the phase correction every run is the same, and so is the average
    for s in singles:
        for name, H in closed_loop_dfs(s).items():
            np.testing.assert_allclose(closed_loop_dfs(avg)[name], H, rtol=1e-10)
        np.testing.assert_allclose(np.abs(avg.coef("u", "t")), np.abs(s.coef("u", "t")), rtol=1e-10)
    np.testing.assert_allclose(np.abs(avg.coef("f_t", "t")), forcing.target(1).amplitudes, rtol=1e-10)
    np.testing.assert_allclose(avg.coef("x", "d"), singles[0].coef("x", "d"), rtol=1e-10)
    r = responses(plant, model, theta, avg.omega_t)
    np.testing.assert_allclose(avg.H_cl_t, r.H_cl_t, rtol=1e-9)


def test_measurement_window_refuses_short_runs_and_fractional_periods():
    x = np.zeros(int(100 * FS))
    with pytest.raises(DataError, match=r"run-in 8.0 s \+ measurement 120.0 s needs 12800 samples"):
        measurement_window(x, FS, RUN_IN, T)
    with pytest.raises(DataError, match="is not an integer"):
        measurement_window(np.zeros(20000), 99.99, RUN_IN, T)
    w = measurement_window(np.arange(12800.0), FS, RUN_IN, T)
    assert w.shape == (12000,) and w[0] == 800.0 and w[-1] == 12799.0
