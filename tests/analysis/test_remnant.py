"""Variance decomposition and the remnant (noise) ratio."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.remnant import noise_ratio, psd, variance_decomposition
from hoid.frequency.spectral import remnant_at
from hoid.frequency.spread import snr_weights
from hoid.frequency.data import SETS, SIGNALS, FrequencyData
from hoid.models.plants import single_integrator
from hoid.models.remnant import RemnantSpec
from hoid.simulate import simulate_time


def _handmade(n_runs=2):
    """Frequency data with known powers: forcing bins k=3, 7 (target), 5 (disturbance);
    remnant bins everywhere else up to 10 with variance 1e-4·k (linear in k)."""
    k = {"t": np.array([3, 7]), "d": np.array([5]), "n": np.array([1, 2, 4, 6, 8, 9, 10])}
    p_n = 1e-4 * k["n"]                      # |X|²/2 at remnant bins
    p_f = {"t": np.array([0.02, 0.01]), "d": np.array([0.005])}  # forcing part (without remnant)
    coefs, per_run = {}, {}
    for s in SETS:
        if s == "n":
            amp = np.sqrt(2 * p_n)
        else:
            amp = np.sqrt(2 * (p_f[s] + 1e-4 * k[s]))  # forcing + remnant interpolated exactly
        c = amp * np.exp(1j * 0.3 * k[s])
        coefs[s] = {sig: c for sig in SIGNALS}
        per_run[s] = {sig: np.repeat(c[None], n_runs, axis=0) for sig in SIGNALS}
    return FrequencyData(k, coefs, 120.0, single_integrator(1.5), 0.0, n_runs, per_run), p_n, p_f


def test_decomposition_known_answer():
    fd, p_n, p_f = _handmade()
    vp = variance_decomposition(fd, "u")
    # remnant at k=3,5,7 interpolated linearly between neighbours: 3e-4, 5e-4, 7e-4
    np.testing.assert_allclose(vp.target, p_f["t"].sum(), rtol=1e-12)
    np.testing.assert_allclose(vp.disturbance, p_f["d"].sum(), rtol=1e-12)
    np.testing.assert_allclose(vp.remnant, p_n.sum() + 1e-4 * (3 + 5 + 7), rtol=1e-12)
    np.testing.assert_allclose(vp.total, vp.target + vp.disturbance + vp.remnant, rtol=1e-12)
    rho = snr_weights(fd.per_run["t"]["u"], fd.k["t"], fd.per_run["n"]["u"], fd.k["n"])
    np.testing.assert_allclose(rho[0], 1 - 1e-4 * np.array([3, 7]) / (p_f["t"] + 1e-4 * np.array([3, 7])))
    w, S = psd(fd, "u")["n"]
    np.testing.assert_allclose(S, p_n / (2 * np.pi / 120.0))


def test_interpolated_remnant_is_capped_at_the_measured_power():
    fd, _, _ = _handmade()
    k_n = fd.k["n"]
    around = np.ones((1, k_n.size))
    # uncapped: the remnant power around the bin (1.0); capped at a weaker bin (0.25): the
    # bin is all remnant and its forced part is zero, never negative
    assert remnant_at(k_n, around, [3])[0, 0] == 1.0
    assert remnant_at(k_n, around, [3], np.array([[0.25]]))[0, 0] == 0.25
    # the same cap in the decomposition: a forcing bin weaker than its remnant
    # neighbours adds no target variance
    weak = fd.per_run["t"]["u"].copy()
    weak[:, 0] = 1e-3 * np.sqrt(2 * 1e-4 * 3)  # power 1e-6 × 3e-4 ≪ interpolated 3e-4
    per_run = {**fd.per_run, "t": {**fd.per_run["t"], "u": weak}}
    coefs = {**fd.coefs, "t": {**fd.coefs["t"], "u": weak[0]}}
    vp = variance_decomposition(dataclasses.replace(fd, coefs=coefs, per_run=per_run), "u")
    p_second = 0.5 * np.abs(weak[0, 1]) ** 2 - 7e-4
    np.testing.assert_allclose(vp.target, p_second, rtol=1e-12)


@pytest.mark.parametrize("nr", [0.3, 0.6])
def test_noise_ratio_equals_the_simulated(case, forcing, nr):
    plant, model, theta = case
    run = simulate_time(plant, model, theta, forcing.target(1), forcing.disturbance,
                        remnant=RemnantSpec(nr), seed=11)
    est = noise_ratio(run.to_frequency_data())[0]
    # the simulator tunes K_r so that the analysis' own estimate (remnant capped at each
    # forcing bin) is nr; what is left is the Nyquist bin and the noiseless loop's
    # residual power at the remnant bins (measured ≤ 5.2e-9 relative): 1e-7
    assert est == pytest.approx(nr, rel=1e-7)
    # against the simulated truth σ²(u_n)/σ²(u) in the window the estimate differs by
    # the interpolation under the forcing sines and the cross term; measured ≤ 1.1 % at
    # this seed — a regression tripwire at 5 %
    assert est == pytest.approx(run.noise_ratio_exact, rel=0.05)