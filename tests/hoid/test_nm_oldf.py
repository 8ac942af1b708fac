"""Multi-loop Fourier-coefficient DFs (Prelim. Eqs. 2.1–2.4): known answers and errors."""

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.frequency.data import FrequencyData
from hoid.models.plants import double_integrator
from hoid.frequency.multiloop import interpolate_coefficients, multiloop_fc
from hoid.nm.scenarios import noiseless_data, reference_case

T = 120.0
KT = np.array([4, 8, 12, 16, 20])
KD = np.array([2, 6, 10, 14, 18, 22])
C_OT, C_OX = 0.8 - 0.3j, 1.5 + 0.4j  # frequency-independent "operator"


def _data(g):
    """Coefficients consistent with U = C_OT F_t − C_OX X whose shapes interpolate exactly."""
    wt, wd = 2 * np.pi * KT / T, 2 * np.pi * KD / T
    Ft, Xt = 0.7 * g(wt), (0.2 + 0.5j) * g(wt)
    Xd = (1.1 - 0.4j) * g(wd)
    fd = 0.3 * np.ones(KD.size, complex)
    coefs = {
        "t": {"f_t": Ft, "f_d": 0 * Ft, "x": Xt, "u": C_OT * Ft - C_OX * Xt, "e": Ft - Xt},
        "d": {"f_t": 0 * Xd, "f_d": fd, "x": Xd, "u": -C_OX * Xd, "e": -Xd},
    }
    return FrequencyData({"t": KT, "d": KD}, coefs, T, double_integrator(5.0), 2.0)


@pytest.mark.parametrize("interp, g", [
    ("linear", lambda w: (1.0 + 2.0 * w) + (0.5 - 1.0 * w) * 1j),           # linear in ω
    ("polar", lambda w: (1.0 + 0.8 * w) * np.exp(1j * (0.2 + 1.3 * w))),    # |.|, ∠ linear
])
def test_known_answer_where_interpolation_is_exact(interp, g):
    w, Hot, Hox, wk = multiloop_fc(_data(g), interp)
    np.testing.assert_array_equal(w, np.sort(2 * np.pi * np.r_[KT, KD] / T))
    inner = wk > 0
    # interior points: the interpolated coefficients are exact, so Eqs. 2.3–2.4 return the
    # operator exactly (rounding only: measured 4e-16)
    np.testing.assert_allclose(Hot[inner], C_OT, rtol=1e-14)
    np.testing.assert_allclose(Hox[inner], C_OX, rtol=1e-14)
    # outer points: k = 2 and 22 (disturbance) lie outside the target range [4, 20]
    np.testing.assert_array_equal(wk, (np.sort(np.r_[KT, KD]) >= 4) & (np.sort(np.r_[KT, KD]) <= 20))


def test_fc_dfs_of_the_reference_loop_are_close_at_low_frequencies():
    data = noiseless_data("DI")
    _, model, theta = reference_case("DI")
    w, Hot, Hox, wk = multiloop_fc(data, "polar")
    rel = np.abs(Hox / model.H_ox(w, theta) - 1)
    # interpolation error is the method's own, with no closed-form bound; below 1 rad/s
    # the grid is dense enough for a few percent, higher up it reaches tens of percent on
    # this sparse 10-sine forcing (Prelim. Sec. 7.3.4, Fig. 7.8).  3 % is a regression
    # tripwire (measured 2.25 % polar on the shipped bentinck2020 set; noiseless and
    # deterministic, so the small margin does not make it flaky)
    assert np.all(rel[(w < 1.0) & (wk > 0)] < 0.03)


def test_interpolation_helper():
    w = np.array([1.0, 2.0, 4.0])
    v = np.array([1 + 1j, 3 + 0j, -1 - 2j])
    # midpoints of binary-exact values: exact (measured 0)
    np.testing.assert_allclose(interpolate_coefficients(w, v, np.array([1.5, 3.0])), [2 + 0.5j, 1 - 1j], rtol=1e-15)
    # outside: held constant
    np.testing.assert_allclose(interpolate_coefficients(w, v, np.array([0.5, 9.0])), [1 + 1j, -1 - 2j], rtol=0)
    with pytest.raises(ParameterError, match="interpolation='cubic' is not allowed"):
        interpolate_coefficients(w, v, w, "cubic")


def test_errors():
    single = noiseless_data("SI", disturbance=False)
    with pytest.raises(DataError, match="needs data with a disturbance forcing function f_d"):
        multiloop_fc(single)
    g = lambda w: 1.0 + 0 * w  # noqa: E731  constant coefficients make X̃/X = F̃/F: singular
    d = _data(g)
    coefs = {s: dict(d.coefs[s]) for s in ("t", "d")}
    coefs["d"]["x"] = np.zeros(KD.size, complex)
    coefs["d"]["u"] = np.zeros(KD.size, complex)
    bad = FrequencyData({"t": KT, "d": KD}, coefs, T, d.plant, 2.0)
    with pytest.raises(DataError, match="multi-loop FC system is singular at omega_t\\[0\\]"):
        multiloop_fc(bad)
