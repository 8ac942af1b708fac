"""A real SDL joystick without hardware: SDL's virtual joystick API drives real runs
through pygame's joystick API; unplugging it mid-run leaves a valid run marked invalid
and a resumable session."""

import json
from dataclasses import replace

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.config import JoystickConfig, LocalConfig
from experiment.replay import replay_run
from experiment.session import Session, SessionOptions
from tests.experiment.lax import lax

import pygame  # a hard dependency: a broken SDL install must fail, not skip


def _axis(k):
    return 0.6 * np.sin(2 * np.pi * k / 80.0)


@pytest.mark.slow
def test_unplugged_stick_gives_invalid_run_and_resumable_session(tmp_path, sdl, smoke_spec):
    spec = lax(smoke_spec.with_timing(run_in=0.5, measurement=1.5))  # 2 s real-time runs
    cfg = LocalConfig(joystick=JoystickConfig(axis=1, sign=-1, gain=2.0))
    vj = sdl()

    def on_step(k):
        vj.set_axis(1, _axis(k))
        if k == 150:
            vj.detach()

    opts = SessionOptions(tmp_path, "S01", input_kind="joystick", headless=True, config=cfg,
                          on_step=on_step, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.DEVICE_LOST  # stopped: the joystick did not come back
    subj = tmp_path / "S01"
    m = json.loads((subj / "session.json").read_text())
    assert m["state"] == "in_progress" and len(m["runs"]) == 1
    rec = m["runs"][0]
    assert rec["status"] == "invalid" and rec["n_samples"] == 151
    run = rf.read_run(subj / rec["file"])
    assert run.status == "invalid" and "removed" in run.meta["status_reason"]
    assert len(run) == 151 and replay_run(run.path).ok
    assert run.meta["input"]["name"] == "Virtual Controller" and run.meta["input"]["guid"]
    # the axis value set after step k is read at step k+1: u = sign*gain*axis, with the
    # default calibration (centre 0, end stops -1/+1); SDL stores axes as int16, so the
    # read-back differs from the set value by at most one count (1/32767)
    expect = -2.0 * _axis(np.arange(150))
    np.testing.assert_allclose(run["u"][1:151], expect, atol=2.0 / 32767 * 1.01)
    np.testing.assert_allclose(run["raw"][1:151], _axis(np.arange(150)), atol=1.01 / 32767)
    assert run.meta["timing"]["frames"] > 0  # frames were drawn on the dummy display

    # plug a stick in again and resume: the familiarisation run is repeated
    vj2 = sdl()
    opts = SessionOptions(tmp_path, "S01", input_kind="joystick", headless=True, config=cfg,
                          resume=True, stop_after_runs=1,
                          on_step=lambda k: vj2.set_axis(1, 0.25), log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    m = json.loads((subj / "session.json").read_text())
    assert [r["status"] for r in m["runs"]] == ["invalid", "complete"]
    assert [r["phase"] for r in m["runs"]] == ["familiarisation"] * 2
    run2 = rf.read_run(subj / m["runs"][1]["file"])
    assert len(run2) == 200 and np.allclose(run2["u"][2:], -0.5, atol=1e-4)
    t = run2.meta["timing"]
    # every step ran once, in order, never early, on the absolute schedule (no drift);
    # how late is up to the machine's load and is measured by the benchmark, not here
    assert t["steps"] == 200 and (np.diff(run2["t_wall"]) > 0).all()
    assert (run2["lateness"] >= 0).all()
    np.testing.assert_allclose(run2["t_wall"] - run2["lateness"], run2["t"], atol=1e-9)


@pytest.mark.slow
def test_stick_unplugged_between_runs_blocks_the_next_run(tmp_path, sdl, smoke_spec):
    spec = lax(smoke_spec.with_timing(run_in=0.2, measurement=0.8))
    vj = sdl()
    n = int(round(spec.timing.duration * spec.timing.fs))

    def on_step(k):
        if k == n - 1:  # after the last sample: the removal is seen on the score screen
            vj.detach()

    opts = SessionOptions(tmp_path, "S02", input_kind="joystick", headless=True,
                          on_step=on_step, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.DEVICE_LOST
    m = json.loads((tmp_path / "S02" / "session.json").read_text())
    assert [r["status"] for r in m["runs"]] == ["complete"]  # no run started without it
    assert m["events"][-1]["reason"] == "joystick not reconnected"
