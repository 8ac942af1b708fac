"""The DFT convention, the remnant-power estimate, and the frequency-data type."""

import numpy as np
import pytest

from hoid.errors import DataError
from hoid.forcing import Multisine
from hoid.frequency.data import FrequencyData, average_runs, from_time_signals, read_parquet
from hoid.models import single_integrator
from hoid.models.operator import PreviewModel
from hoid.simulate import simulate_frequency
from hoid.frequency.spectral import all_coefficients, fourier_coefficients, remnant_power

T, FS = 40.0, 50.0


def test_fourier_coefficients_of_multisine_exact():
    k = np.array([2, 5, 11, 37])
    A = np.array([0.5, 0.3, 0.1, 0.05])
    ph = np.array([0.3, -1.2, 2.0, 0.0])
    t = np.arange(int(T * FS)) / FS
    x = sum(a * np.sin(2 * np.pi * n / T * t + p) for n, a, p in zip(k, A, ph))
    X = fourier_coefficients(x, FS, k)
    # A sin(w t + phi) -> A e^{j(phi - pi/2)}; float64 DFT of 2000 samples: 1e-12
    np.testing.assert_allclose(X, A * np.exp(1j * (ph - np.pi / 2)), atol=1e-12)
    # other harmonics carry nothing
    others = np.setdiff1d(np.arange(1, 60), k)
    assert np.max(np.abs(fourier_coefficients(x, FS, others))) < 1e-12
    with pytest.raises(DataError, match="harmonics must lie in 0..1000"):
        fourier_coefficients(x, FS, [1001])


def test_remnant_power_interpolates_forcing_bins():
    # white noise: remnant estimate over all bins ~ total variance; a strong sine at a
    # forcing bin must not count as remnant
    rng = np.random.default_rng(3)
    n = 20000
    noise = rng.standard_normal(n)
    t = np.arange(n)
    x = noise + 10 * np.sin(2 * np.pi * 50 * t / n)
    rem, tot = remnant_power(all_coefficients(x), [50])
    # var(noise) = 1; the 10-amplitude sine adds 50 to the total only.  The sample
    # variance of 20000 normals has a relative sd of 1 %: tolerance 4 %.
    assert rem == pytest.approx(np.var(noise), rel=0.04)
    # run variances leave DC and the Nyquist bin out (its share of var(x) is |X_N/2|²/4)
    nyquist = abs(all_coefficients(x)[-1]) ** 2 / 4
    assert nyquist > 0
    assert tot == pytest.approx(np.var(x) - nyquist, rel=1e-9)


def _si_data():
    ft = Multisine([3, 7, 13], [0.3, 0.3, 0.03], [0.1, 1.0, 2.0], T)
    fd = Multisine([4, 9, 17], [0.1, 0.1, 0.01], [0.5, 0.2, 1.0], T)
    m = PreviewModel("SI")
    th = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.6, T_lf=0.15)
    return simulate_frequency(single_integrator(1.5), m, th, ft, fd, meta={"preview_time": 2.0}), m, th


def test_parquet_round_trip(tmp_path):
    d, _, _ = _si_data()
    p = d.to_parquet(tmp_path / "fd.parquet")
    back = read_parquet(p)
    for s in "tdn":
        np.testing.assert_array_equal(back.k[s], d.k[s])
        for sig in ("f_t", "f_d", "u", "x", "e"):
            np.testing.assert_array_equal(back.coef(sig, s), d.coef(sig, s))
    assert back.plant == d.plant and back.preview_time == 2.0 and back.n_runs == 1
    with pytest.raises(FileExistsError):
        d.to_parquet(p)


def test_read_errors(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet at all")
    with pytest.raises(DataError, match="bad.parquet: not a readable Parquet file"):
        read_parquet(bad)
    with pytest.raises(DataError, match="no such frequency-data file"):
        read_parquet(tmp_path / "missing.parquet")


def test_validation_errors():
    d, _, _ = _si_data()
    coefs = {s: dict(c) for s, c in d.coefs.items()}
    coefs["t"]["u"] = coefs["t"]["u"].copy()
    coefs["t"]["u"][1] = np.nan
    with pytest.raises(DataError, match="u at set 't' contains NaN"):
        FrequencyData(d.k, coefs, d.base_period, d.plant)
    with pytest.raises(DataError, match="overlap"):
        FrequencyData({"t": [3, 7], "d": [7]}, {}, T, d.plant)
    coefs = {s: dict(c) for s, c in d.coefs.items()}
    coefs["d"]["x"] = coefs["d"]["x"][:2]
    with pytest.raises(DataError, match="x at set 'd' has 2 values but there are 3 harmonics"):
        FrequencyData(d.k, coefs, d.base_period, d.plant)


def test_phase_corrected_average_leaves_noiseless_data_unchanged():
    m = PreviewModel("SI")
    th = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.6, T_lf=0.15)
    fd = Multisine([4, 9, 17], [0.1, 0.1, 0.01], [0.5, 0.2, 1.0], T)
    runs = []
    for seed in range(5):
        ph = np.random.default_rng(seed).uniform(0, 2 * np.pi, 3)
        runs.append(simulate_frequency(single_integrator(1.5), m, th, Multisine([3, 7, 13], [0.3, 0.3, 0.03], ph, T), fd))
    avg = average_runs(runs)
    assert avg.n_runs == 5
    # DFs are unchanged by the rotation and equal every run's (rounding only)
    for r in runs:
        np.testing.assert_allclose(avg.H_cl_t, r.H_cl_t, rtol=1e-13)
        np.testing.assert_allclose(avg.H_cl_d, r.H_cl_d, rtol=1e-13)
    # the averaged target is the phase-zero sine A e^{-j pi/2}
    np.testing.assert_allclose(avg.coef("f_t", "t"), np.array([0.3, 0.3, 0.03]) * -1j, atol=1e-15)


def test_from_time_signals_sets():
    t = np.arange(int(T * FS)) / FS
    ft = Multisine([3, 7], [0.3, 0.1], [0.0, 1.0], T)
    sig = {"f_t": ft.signal(t), "f_d": np.zeros_like(t), "u": np.zeros_like(t), "x": np.zeros_like(t)}
    sig["e"] = sig["f_t"]
    d = from_time_signals(sig, fs=FS, base_period=T, k_t=[3, 7], omega_max=2.0, plant=single_integrator())
    # remnant bins: 1..floor(2*40/(2 pi)) = 1..12 without 3 and 7
    assert d.k["n"].tolist() == [1, 2, 4, 5, 6, 8, 9, 10, 11, 12]
    assert not d.has_disturbance
    with pytest.raises(DataError, match="no disturbance"):
        d.H_cl_d
    with pytest.raises(DataError, match="signal 'u' has 10 samples"):
        from_time_signals(dict(sig, u=np.zeros(10)), fs=FS, base_period=T, k_t=[3, 7], plant=single_integrator())
