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


def test_run_events_reach_the_window_side_in_order_with_their_steps(tmp_path, smoke_spec):
    # fast mode: the single-thread loop looks at events every 50 steps, so the steps are
    # known: Esc at k = 50, N at k = 150; then 20 Esc/N pairs at once at k = 250 -- more
    # than the ring holds between two reads: the first 24 are counted as lost, the last
    # 16 come through; finally Esc at 300 and Y at 350 end the run (aborted, 350 rows)
    import pygame

    from experiment.control_step import EV_SLOTS

    def key(k):
        return pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="")

    plan = {1: [key(pygame.K_ESCAPE)], 3: [key(pygame.K_n)],
            5: [key(pygame.K_ESCAPE), key(pygame.K_n)] * 20,
            6: [key(pygame.K_ESCAPE)], 7: [key(pygame.K_y)]}
    calls = [0]

    def poll():
        evs = plan.get(calls[0], [])
        calls[0] += 1
        return evs

    got = []
    spec = smoke_spec.with_timing(run_in=0.5, measurement=3.5)
    req = RunRequest(spec.condition("SI-td"), "training", 1, 1, 1,
                     tmp_path / "S_SI-td_train_r001.parquet", {"subject": "S"}, seed=9)
    out = execute_run(spec, req, VirtualInput(OperatorFactory()), realtime=False,
                      poll_events=poll, on_event=got.append)
    assert (out.status, out.n_samples) == ("aborted", 350)
    pairs = [("esc pressed", None), ("esc answered", "continue")] * (EV_SLOTS // 2)
    assert [(e["what"], e.get("k"), e.get("answer"), e.get("count")) for e in got] == [
        ("esc pressed", 50, None, None), ("esc answered", 150, "continue", None),
        ("run events lost", None, None, 40 - EV_SLOTS),
        *[(w, 250, a, None) for w, a in pairs],
        ("esc pressed", 300, None, None), ("esc answered", 350, "end the run", None)]
    assert all(e["lsl_time"] is None for e in got if "k" in e)  # no LSL clock in this run
