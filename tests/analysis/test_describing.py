"""Describing functions: closed loop exact on noiseless virtual-operator data, the
multi-loop FC open-loop DFs within the measured interpolation error, the spread."""

from __future__ import annotations

import numpy as np
import pytest

from hoid.frequency.describing import describing_functions
from hoid.errors import DataError
from hoid.frequency.data import average_runs
from hoid.models.loop import responses
from hoid.simulate import simulate_time


@pytest.fixture(scope="module")
def noiseless(case, forcing):
    plant, model, theta = case
    # oversample 80 (internal step 0.125 ms): the simulator's hold error (ωh)²/12 is
    # ≤ 3e-7 at the highest forcing frequency (16 rad/s), below the 1e-6 asked for
    runs = [simulate_time(plant, model, theta, forcing.target(r), forcing.disturbance, oversample=80)
            for r in (1, 2)]
    return case, average_runs([r.to_frequency_data() for r in runs])


def test_closed_loop_dfs_equal_the_model(noiseless):
    (plant, model, theta), fd = noiseless
    D = describing_functions(fd)
    for name, s in (("H_cl_t", "t"), ("H_cl_d", "d")):
        r = responses(plant, model, theta, fd.omega(s))
        true = r.H_cl_t if s == "t" else r.H_cl_d
        np.testing.assert_allclose(D.response(name).H, true, rtol=1e-6)
    # measured open loops follow from the same coefficients; the division by E = F − X
    # can amplify the closed-loop error by up to |1 + H_ol| (≈ 115 at low ω here), so no
    # useful theory bound: regression tripwire (measured 4.0e-7, as the closed loops)
    r = responses(plant, model, theta, fd.omega_t)
    np.testing.assert_allclose(D.response("H_ol_t").H, r.H_ol_t, rtol=2e-6)
    r = responses(plant, model, theta, fd.omega_d)
    np.testing.assert_allclose(D.response("H_ol_d").H, r.H_ol_d, rtol=2e-6)
    # the same DFs as frequency responses: grid and values travel together
    ol = D.response("H_ol_d")
    np.testing.assert_array_equal(ol.omega, fd.omega_d)
    assert ol.n_runs == fd.n_runs == 2
    ot = D.response("H_ot")  # subsystem DF on ω_t ∪ ω_d, sorted
    np.testing.assert_array_equal(ot.omega, np.sort(np.concatenate([fd.omega_t, fd.omega_d])))
    with pytest.raises(DataError, match="no describing function 'H_xx'"):
        D.response("H_xx")


# Interpolation error of the multi-loop FC method on these forcing functions, measured
# on noiseless data (docs/analysis.md): below 2 rad/s, where target and disturbance
# frequencies interleave densely, the largest relative error of the normalised
# interpolation is 0.006 (SI, linear), 0.004 (SI, polar), 0.065 (DI, linear), 0.041
# (DI, polar); above 2 rad/s neighbouring points are up to an octave apart around the
# crossover and neuromuscular peak and errors reach O(1).  No closed-form bound: these
# are regression tripwires, those maxima with ~30 % margin (noiseless and deterministic,
# so the small margin does not make them flaky).
_BOUND = {"SI": 0.01, "DI": 0.085}


@pytest.mark.parametrize("interpolation", ["linear", "polar"])
def test_multiloop_fc_within_the_measured_interpolation_error(noiseless, interpolation):
    (plant, model, theta), fd = noiseless
    D = describing_functions(fd, interpolation=interpolation)
    for s in ("t", "d"):
        w = fd.omega(s)
        r = responses(plant, model, theta, w)
        _, _, ex, _ = D.at_set("H_ot", s)
        low = (w < 2.0) & ~ex
        assert low.sum() >= 3
        for name, true in (("H_ot", r.H_ot), ("H_ox", r.H_ox)):
            err = np.abs(D.at_set(name, s)[1] / true - 1)
            assert err[low].max() < _BOUND[plant.kind], (name, s, err)
    # structural exactness: at ω_d, F_t = 0, so U = −H_ox X there without interpolation;
    # the ratio does not see the simulator's hold error: regression tripwire (measured
    # 7.4e-12, against 4e-7 for the closed loops)
    r = responses(plant, model, theta, fd.omega_d)
    np.testing.assert_allclose(D.at_set("H_ox", "d")[1], r.H_ox, rtol=3e-11)
    # outer points of each set need extrapolation and are flagged
    assert D.at_set("H_ot", "t")[2][0] and D.at_set("H_ot", "d")[2][-1]


def test_normalised_interpolation_is_not_worse_than_raw(noiseless):
    (plant, model, theta), fd = noiseless
    errs = {}
    for norm in (True, False):
        D = describing_functions(fd, normalise=norm)
        w = fd.omega_t
        r = responses(plant, model, theta, w)
        _, H, ex, _ = D.at_set("H_ox", "t")
        errs[norm] = np.median(np.abs(H / r.H_ox - 1)[~ex])
    assert errs[True] <= errs[False]


def test_spread_is_zero_for_identical_noiseless_runs(noiseless):
    _, fd = noiseless
    D = describing_functions(fd)
    # phase-corrected noiseless runs are identical: the simulator's hold error depends on
    # frequency only and is the same in both runs, leaving rounding (measured <= 6e-13)
    assert D.spread["H_cl_t"] < 1e-11 and D.spread["H_cl_d"] < 1e-11
    assert set(D.spread) == {"H_cl_t", "H_cl_d", "H_ol_t", "H_ol_d", "H_ot", "H_ox"}
