"""SSID results say how sure they are: at-bound flags against the pool's limits, no
curvature errors at a grid point (intervals come from run resampling); the τ_f grid ends
at the preview shown."""

import dataclasses

import numpy as np
import pytest

from hoid.identify import get_method
from hoid.identify.uncertainty import at_bound
from hoid.nm.scenarios import noiseless_data


@pytest.fixture(scope="module")
def di():
    return noiseless_data("DI")


def test_ssid_flags_and_stderr(di):
    r = get_method("SSID")(di, density=1, progress=False)
    lims = {k: (v[0], v[1]) for k, v in r.extra["pool"]["grids"].items()}
    assert r.at_bound == at_bound(r.params, lims)
    assert "K_f" not in lims          # found in closed form: never flagged
    # a grid optimum is no stationary point of a continuous cost: no curvature "errors"
    assert r.uncertainty_method == "" and r.stderr == {}


def test_ssid_look_ahead_grid_ends_at_the_preview(di):
    r = get_method("SSID")(dataclasses.replace(di, preview_time=0.5), density=1, progress=False)
    lo, hi, n = r.extra["pool"]["grids"]["tau_f"]
    assert (lo, hi) == (0.3, 0.5) and r.params["tau_f"] <= 0.5
    full = get_method("SSID")(di, density=1, progress=False)
    assert full.extra["pool"]["grids"]["tau_f"][:2] == [0.3, 2.0]
    assert np.isfinite(full.cost)
