"""Multisine forcing functions: signal, spectrum, design, shipped sets."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.resources import forcing_dir
from hoid.frequency.spectral import all_coefficients, bin_power, fourier_coefficients
from hoid.forcing import (ForcingSet, Multisine, amplitude_profile, available_forcing,
                          choose_phases, crest_factors, design_multisine, design_pair, forcing_from_mapping,
                          interleaved_harmonics, load_forcing)

ROOT = Path(__file__).resolve().parents[2]
HM_INCH = 5.45 / 2.6 / 2.54   # 1 hash mark (App. 3.1.1)


@pytest.fixture(scope="module")
def design_script():
    spec = importlib.util.spec_from_file_location("design_forcing", ROOT / "scripts" / "design_forcing.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_single_sine_known_values():
    # T = 2π s, n = 1 → ω = 1 rad/s
    m = Multisine([1], [2.0], [0.0], 2 * np.pi)
    # closed forms: rounding only (measured <= 2.5e-16)
    assert m.omega.tolist() == pytest.approx([1.0], rel=1e-15, abs=0)
    assert m.signal(np.pi / 2) == pytest.approx(2.0, abs=1e-14)
    assert m.signal(0.0, derivative=1) == pytest.approx(2.0, abs=1e-14)   # A ω cos(0)
    assert m.signal(0.0, derivative=2) == pytest.approx(0.0, abs=1e-14)
    assert m.variance == pytest.approx(2.0, rel=1e-15, abs=0)    # A²/2
    assert m.signal(np.zeros((2, 3))).shape == (2, 3)


def test_read_ahead_is_a_time_shift():
    m = load_forcing("bentinck2020").target(1)
    t = np.linspace(0, 10, 101)
    # f(t + τ) evaluated directly equals the signal sampled τ later: the same sines at
    # arguments that differ by rounding only (measured 1.6e-15)
    assert np.allclose(m.signal(t + 2.0), m.sample(10.0, 10.1, t0=2.0)[1], rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ["vanderel2016", "bentinck2020", "smoke"])
def test_spectrum_power_only_at_harmonics(name):
    fs_ = load_forcing(name)
    for sig in (fs_.target(1), fs_.disturbance):
        T = sig.base_period
        _, x2 = sig.sample(100.0, 2 * T)   # two base periods: harmonic n on bin 2n
        coefs = all_coefficients(x2)
        power = bin_power(coefs)
        bins = 2 * sig.harmonics
        mask = np.zeros(power.size, dtype=bool)
        mask[bins] = True
        # leakage-free: off-harmonic power is round-off (measured <= 4e-29 inch² against
        # >= 7e-5 at the harmonics); coefficients exact up to rounding (measured 3e-14
        # relative, 1e-14 absolute)
        assert power[~mask].max() < 1e-27
        assert np.allclose(np.abs(coefs[bins]), sig.amplitudes, rtol=1e-12, atol=0)
        assert np.allclose(coefs[bins], sig.amplitudes * np.exp(1j * (sig.phases - np.pi / 2)), rtol=0, atol=1e-12)
        assert np.allclose(fourier_coefficients(x2, 100.0, bins), coefs[bins], rtol=0, atol=0)
        # Parseval over whole periods: rounding only (measured 1.9e-15, 7.8e-16)
        assert power.sum() == pytest.approx(sig.variance, rel=1e-13, abs=0)
        _, x = sig.sample(100.0, T)
        assert np.var(x) == pytest.approx(sig.variance, rel=5e-14, abs=0)


def test_crest_factor_fft_matches_dense_sampling():
    m = load_forcing("vanderel2016").target(2)
    _, x = m.sample(1000.0, m.base_period)
    dense = np.max(np.abs(x)) / m.std
    # FFT grid of >= 32 samples per period of the highest sine: low by <= 1 - cos(π/32) = 0.5 %
    assert m.crest_factor() == pytest.approx(dense, rel=5e-3)
    assert m.crest_factor() <= dense + 1e-12


def test_validation_errors():
    with pytest.raises(ParameterError, match="distinct"):
        Multisine([2, 2], [1, 1], [0, 0], 10)
    with pytest.raises(ParameterError, match="must be integers"):
        Multisine([1.5], [1], [0], 10)
    with pytest.raises(ParameterError, match=">= 0"):
        Multisine([1], [-1], [0], 10)
    with pytest.raises(ParameterError, match="equal lengths"):
        Multisine([1, 2], [1], [0, 0], 10)
    with pytest.raises(ParameterError, match="base_period"):
        Multisine([1], [1], [0], 0)
    with pytest.raises(ParameterError, match="whole number"):
        Multisine([1], [1], [0], 10).sample(100.0, 0.0155)


def test_immutable_and_roundtrip():
    m = load_forcing("smoke").target(2)
    with pytest.raises(ValueError):
        m.phases[0] = 1.0
    d = json.loads(json.dumps(m.to_dict()))
    assert Multisine.from_dict(d) == m
    assert hash(Multisine.from_dict(d)) == hash(m)
    m2 = m.with_phases(np.zeros(m.n_sines))
    assert m2 != m and np.array_equal(m2.harmonics, m.harmonics)
    fs_ = load_forcing("smoke")
    assert ForcingSet.from_dict(json.loads(json.dumps(fs_.to_dict()))).targets == fs_.targets


def test_forcing_set_checks():
    a = Multisine([1, 3], [1, 1], [0, 0], 10)
    with pytest.raises(DataError, match=r"overlap the target"):
        ForcingSet("x", (a,), Multisine([3, 4], [1, 1], [0, 0], 10))
    with pytest.raises(DataError, match="phases only"):
        ForcingSet("x", (a, Multisine([1, 5], [1, 1], [0, 0], 10)))
    with pytest.raises(ParameterError, match=r"allowed are 1\.\.1"):
        ForcingSet("x", (a,)).target(0)
    bad = {"base_period": 10.0, "target": {"harmonics": [1, 2], "amplitudes": [1, 1], "phases": [0, 0]},
           "disturbance": {"harmonics": [2, 5], "amplitudes": [1, 1], "phases": [0, 0]}}
    with pytest.raises(DataError, match=r"f\.toml: key 'disturbance\.harmonics' = \[2, 5\].*overlap"):
        forcing_from_mapping(bad, origin="f.toml")
    with pytest.raises(DataError, match="unknown forcing set 'nope'"):
        load_forcing("nope")


def test_save_never_overwrites(tmp_path):
    fs_ = load_forcing("smoke")
    p = fs_.save(tmp_path / "s.toml")
    assert load_forcing(p).targets == fs_.targets
    assert load_forcing(p).disturbance == fs_.disturbance
    with pytest.raises(DataError, match="never overwritten"):
        fs_.save(p)


def test_vanderel2016_as_printed():
    f = load_forcing("vanderel2016")
    assert f.n_realisations == 5 and f.targets[0].n_sines == 20 and f.disturbance.n_sines == 20
    assert f.base_period == 120.0
    # printed frequencies are n·2π/120 rounded to 3 decimals (np.round gives the printed
    # double: measured 0)
    assert np.allclose(np.round(f.target(1).omega, 3), f.meta["printed_omega_target"], rtol=0, atol=1e-12)
    assert np.allclose(np.round(f.disturbance.omega, 3), f.meta["printed_omega_disturbance"], rtol=0, atol=1e-12)
    # σ² by hand: 8·0.240²/2 + 12·0.057²/2 = 0.249894; 8·0.093²/2 + 12·0.029²/2 = 0.039642
    # (rounding only: measured <= 7e-18)
    assert f.target(3).variance == pytest.approx(0.249894, abs=1e-15)
    assert f.disturbance.variance == pytest.approx(0.039642, abs=1e-15)
    assert f.target(1).phases[0] == 3.646 and f.target(5).phases[-1] == 4.165
    assert f.disturbance.phases[2] == 6.283


def test_bentinck2020_design_spec():
    f = load_forcing("bentinck2020")
    t, d = f.target(1), f.disturbance
    assert f.n_realisations == 5 and t.n_sines == d.n_sines == 10 and f.base_period == 120.0
    # scaled to the design σ: rounding only (measured 0)
    assert t.std == pytest.approx(0.5, rel=1e-14, abs=0) and d.std == pytest.approx(0.2, rel=1e-14, abs=0)
    assert not set(t.harmonics) & set(d.harmonics)
    # 6th sine at the bandwidth: the nearest harmonic, within half the spacing 2π/120
    # (measured 1.518, 0.018 off)
    assert t.omega[5] == pytest.approx(1.5, abs=np.pi / 120)
    for s in (t, d):
        # 20 dB down above k = 6 (one scaling of the design: measured 0)
        assert np.allclose(s.amplitudes[6:], 0.1 * s.amplitudes[0], rtol=1e-14, atol=0)
        assert np.allclose(s.amplitudes[:6], s.amplitudes[0], rtol=1e-14, atol=0)
    cfs = [x.crest_factor() for x in f.targets]
    # brute force: Σ A_k sin(ω_k t + φ_k) on a 0.5 ms grid over the base period (the peak
    # low by < 1 − cos(ω_max·0.25 ms) ≈ 1e-5) over the exact σ = sqrt(Σ A_k²/2).  The
    # FFT peak, at 32 samples per period of the highest sine, is low by at most
    # 1 − cos(π/32) = 0.5 %, never high
    tt = np.arange(0.0, f.base_period, 5e-4)
    for x, cf in zip(f.targets, cfs):
        peak = np.max(np.abs(np.sum(x.amplitudes[:, None] * np.sin(x.omega[:, None] * tt + x.phases[:, None]), axis=0)))
        brute = peak / np.sqrt(np.sum(x.amplitudes ** 2) / 2)
        assert brute * np.cos(np.pi / 32) <= cf <= brute * (1 + 1e-12)
        assert cf == pytest.approx(brute, rel=5e-3)
    # the stored values are these
    assert cfs == pytest.approx(f.meta["target_crest_factors"], rel=1e-13, abs=0)
    assert all(2.2 < c < 3.5 for c in cfs)    # moderate: inside the 5-95 % range of random phases
    # σ_t² = 1.61 cm², σ_d² = 0.26 cm² (App. 6.1.1) ↔ 0.5 and 0.2 inch, to print precision
    assert (t.std * 2.54) ** 2 == pytest.approx(1.61, abs=0.005)
    assert (d.std * 2.54) ** 2 == pytest.approx(0.26, abs=0.005)


def test_sheffler2019_peak_bound():
    f = load_forcing("sheffler2019")
    assert f.n_realisations == 40 and not f.has_disturbance and f.base_period == 60.0
    assert f.target(1).harmonics.tolist() == list(range(1, 31))
    assert np.allclose(f.target(1).amplitudes, HM_INCH / 3, rtol=1e-14, atol=0)   # stored in full (measured 0)
    t = np.arange(0, 60, 5e-3)   # 200 Hz: 400 samples per period of the 0.5 Hz top sine (peak low by < 3e-5)
    peaks = [np.max(np.abs(m.signal(t))) / HM_INCH for m in f.targets]
    assert max(peaks) < 2.6
    assert len({m.phases.tobytes() for m in f.targets}) == 40


@pytest.mark.parametrize("name", ["smoke", "bentinck2020"])
def test_committed_designs_reproduce(design_script, name):
    assert design_script.same_design(design_script.DESIGNS[name](), load_forcing(name))


def test_design_seeded_and_scaled():
    kw = dict(base_period=60.0, std=0.3, n_sines=6, bandwidth=1.5, n_realisations=3, n_candidates=300)
    a = design_multisine(seed=1, **kw)
    b = design_multisine(seed=1, **kw)
    c = design_multisine(seed=2, **kw)
    assert a.signals == b.signals and a.signals != c.signals
    # scaling and the crest-factor evaluation: rounding only (measured 0)
    assert all(s.std == pytest.approx(0.3, rel=1e-14, abs=0) for s in a.signals)
    assert [s.crest_factor() for s in a.signals] == pytest.approx(a.crest_factors, rel=1e-14, abs=0)
    lo, hi = a.candidate_crest_range
    assert lo <= min(a.crest_factors) and max(a.crest_factors) <= hi
    banded = design_multisine(seed=1, crest_band=(2.0, 2.4), **kw)
    assert all(2.0 <= x <= 2.4 for x in banded.crest_factors)
    with pytest.raises(ParameterError, match="only 0 of 300"):
        design_multisine(seed=1, crest_band=(1.0, 1.2), **kw)


def test_choose_phases_picks_closest_to_target():
    h, a = np.array([2, 5, 11]), np.ones(3)
    pc = choose_phases(h, a, n_realisations=4, seed=3, n_candidates=200, target_crest=2.0)
    rng = np.random.default_rng(3)
    cand = crest_factors(h, a, rng.uniform(0, 2 * np.pi, (200, 3)))
    best = np.sort(np.abs(cand - 2.0))[:4]
    # the same candidates and crest factors: rounding only (measured 0)
    assert np.abs(pc.crest_factors - 2.0) == pytest.approx(best, rel=1e-14, abs=0)


def test_interleaved_and_profile():
    ht, hd = interleaved_harmonics(10, base_period=120.0, bandwidth=1.5, k_bandwidth=6, omega_high=16.0)
    assert len(ht) == len(hd) == 10 and not set(ht) & set(hd)
    assert np.all(np.diff(ht) > 0) and np.all(ht < hd)      # interleaved: t1 < d1 < t2 < ...
    assert np.all(hd[:-1] < ht[1:])
    a = amplitude_profile([2, 3, 40], base_period=120.0, bandwidth=1.5, attenuation=0.1, std=1.0)
    # n <= round(1.5·120/2π) = 29 flat; σ² = (2A² + 0.01A²)/2 = 1 → A = sqrt(2/2.01)
    assert a == pytest.approx([math.sqrt(2 / 2.01)] * 2 + [0.1 * math.sqrt(2 / 2.01)], rel=1e-14, abs=0)  # measured 0


def test_design_pair_small():
    p = design_pair(name="t", base_period=30.0, n_sines=4, k_bandwidth=2, bandwidth=1.5, attenuation=0.1,
                    target_std=0.5, disturbance_std=0.2, seed=5, n_realisations=2, omega_high=10.0,
                    n_candidates=200)
    assert p.forcing.n_realisations == 2 and p.disturbance_crest_factor == pytest.approx(
        p.forcing.disturbance.crest_factor(), rel=1e-14, abs=0)   # the same evaluation (measured 0)
    assert not set(p.forcing.target(1).harmonics) & set(p.forcing.disturbance.harmonics)


def test_shipped_sets_listed():
    assert {"vanderel2016", "bentinck2020", "sheffler2019", "smoke"} <= set(available_forcing())
    for n in available_forcing():
        assert load_forcing(n).source, n
    assert (forcing_dir() / "bentinck2020.toml").is_file()


def test_plant_input_disturbance_has_the_designed_effect_at_the_output():
    # H_ce * f_d,in = f_d at every disturbance frequency, by construction per sine:
    # for DI 5/s^2 at w: |H| = 5/w^2, angle = pi, so A_in = A w^2/5 and phi_in = phi - pi
    from hoid.forcing import plant_input_disturbance
    from hoid.models import double_integrator

    fd = Multisine([3, 7], [0.2, 0.1], [0.5, 1.0], 60.0)
    fin = plant_input_disturbance(fd, double_integrator(5.0))
    w = fd.omega
    # closed form: rounding only (measured 0 and 1.4e-16)
    np.testing.assert_allclose(fin.amplitudes, fd.amplitudes * w**2 / 5.0, rtol=1e-14)
    out = double_integrator(5.0).freqresp(w) * fin.amplitudes * np.exp(1j * fin.phases)
    np.testing.assert_allclose(out, fd.amplitudes * np.exp(1j * fd.phases), rtol=1e-14)
