"""The forcing-presence check: declared harmonics against the recorded forcing signal."""

from __future__ import annotations

import numpy as np
import pytest

from hoid.errors import DataError
from hoid.forcing import load_forcing
from hoid.frequency.presence import MIN_COVERAGE, MIN_RATIO_DB, best_match, check_forcing, forcing_presence

FS = 100.0


@pytest.fixture(scope="module")
def bentinck():
    f = load_forcing("bentinck2020")
    t = np.arange(int((8.0 + 2 * f.base_period) * FS)) / FS      # run-in + two base periods
    return f, t, f.target(1).signal(t), f.disturbance.signal(t)


def _window(x, run_in, T):
    return x[int(run_in * FS):int((run_in + T) * FS)]


def test_a_recorded_forcing_passes_by_hundreds_of_dB(bentinck):
    f, t, ft, fd = bentinck
    T = f.base_period
    res = check_forcing({"f_t": ft, "f_d": fd}, fs=FS, run_in=8.0, measurement=T,
                        k_t=f.target(1).harmonics, k_d=f.disturbance.harmonics)
    assert [r.signal for r in res] == ["f_t", "f_d"]
    for r in res:
        assert r.present and r.coverage > 1 - 1e-12 and r.ratio_db.min() > 150
    # a noisy, quantised channel still passes: white noise at 5 % of the signal's rms,
    # 1/256-inch steps
    rng = np.random.default_rng(1)
    x = np.round((ft + 0.05 * ft.std() * rng.standard_normal(ft.size)) * 256) / 256
    r = forcing_presence(_window(x, 8.0, T), f.target(1).harmonics)
    assert r.present and r.ratio_db.min() > MIN_RATIO_DB and r.coverage > MIN_COVERAGE


@pytest.mark.parametrize("case", ["shifted", "subset", "window"])
def test_a_wrong_declaration_is_refused_with_the_best_match(bentinck, case):
    f, t, ft, fd = bentinck
    T, k = f.base_period, np.asarray(f.target(1).harmonics)
    decl = {"shifted": (k + 1, T), "subset": (k[:-2], T), "window": (k, T - 10.0)}[case]
    with pytest.raises(DataError) as e:
        check_forcing({"f_t": ft}, fs=FS, run_in=8.0, measurement=decl[1], k_t=decl[0], where="r.parquet")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("r.parquet: the declared target forcing is not in the recording")
    assert f"best match in the recording: base period {T:g} s, {k.size} harmonics " \
               f"[{', '.join(map(str, k))}]" in msg
    if case == "subset":
        assert f"power at undeclared harmonics [{k[-2]}, {k[-1]}]" in msg


def test_doubled_base_period_is_the_same_forcing(bentinck):
    """Two base periods with every harmonic doubled describe the same signal: accepted."""
    f, t, ft, fd = bentinck
    k = np.asarray(f.target(1).harmonics)
    r = forcing_presence(_window(ft, 8.0, 2 * f.base_period), 2 * k)
    assert r.present


def test_best_match_from_autocorrelation(bentinck):
    f, t, ft, fd = bentinck
    m = best_match(ft[int(8 * FS):], FS)
    assert m.base_period == pytest.approx(f.base_period, abs=1 / FS)
    assert m.harmonics == tuple(int(k) for k in f.target(1).harmonics)
    assert best_match(np.zeros(1000), FS) is None
    rng = np.random.default_rng(0)
    assert best_match(rng.standard_normal(4000), FS) is None        # no line spectrum


def test_a_declared_disturbance_without_a_recording(bentinck):
    f, t, ft, fd = bentinck
    with pytest.raises(DataError, match="no f_d signal"):
        check_forcing({"f_t": ft, "f_d": 0 * ft}, fs=FS, run_in=8.0, measurement=f.base_period,
                      k_t=f.target(1).harmonics, k_d=f.disturbance.harmonics, where="r")
