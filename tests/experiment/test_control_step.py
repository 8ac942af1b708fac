"""One control step for every loop: runs match, bit for bit, runs recorded before the
control process and the single-thread loop shared it."""

from pathlib import Path

import numpy as np
import pytest

from experiment import runfile as rf
from experiment.inputs import VirtualInput
from experiment.replay import replay_run
from experiment.runloop import RunRequest, execute_run
from experiment.virtual import OperatorFactory

RECORDED = Path(__file__).resolve().parents[1] / "data" / "control_step"


@pytest.mark.parametrize("loop", ["single-thread", "thread"])
@pytest.mark.parametrize("name", ["SI-td", "DI-t"])
def test_runs_match_the_recorded_runs_bit_for_bit(tmp_path, smoke_spec, name, loop):
    # the reference files were written by the fast (single-thread) loop as it was before
    # the loops shared their step: the smoke protocol, 0.5 s run-in + 1.5 s, virtual
    # operator seed 9, target realisation 1; SI-td has the plant-input disturbance
    ref = rf.read_run(RECORDED / f"S_{name}_train_r001.parquet")
    spec = smoke_spec.with_timing(run_in=0.5, measurement=1.5)
    cond = spec.condition(name)
    req = RunRequest(cond, "training", 1, 1, 1, tmp_path / f"S_{name}_train_r001.parquet",
                     {"subject": "S"}, seed=9)
    out = execute_run(spec, req, VirtualInput(OperatorFactory()), realtime=loop != "single-thread",
                      priority="normal", loop=loop)
    assert out.status in ("complete", "timing") and out.n_samples == len(ref) == 200
    run = rf.read_run(out.path)
    assert run.meta["timing"]["loop"] == loop and replay_run(out.path).ok
    assert np.any(run["u"] != 0.0)  # the operator acted: equal columns are not all zeros
    for c in ("u", "x", "e", "raw", "f_t", "f_d"):
        np.testing.assert_array_equal(run[c], ref[c], err_msg=c)
