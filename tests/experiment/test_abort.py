"""Esc during a run asks for confirmation: Y ends the run as aborted (kept), N goes on."""

import json

import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.inputs import prepare_sdl_environment
from experiment.session import Session, SessionOptions
from tests.experiment.lax import lax

import pygame  # a hard dependency: a broken SDL install must fail, not skip


def _key(k):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k))


def test_escape_confirm_aborts_and_escape_cancel_continues(tmp_path, smoke_spec):
    prepare_sdl_environment(headless=True)
    spec = lax(smoke_spec.with_timing(run_in=0.2, measurement=0.8))  # 1 s real-time runs

    def on_step(k):
        # run 1: Esc at step 20, then N (continue), Esc again at 40 and Y (end the run)
        if runs_started[0] == 1:
            if k == 20:
                _key(pygame.K_ESCAPE)
            elif k == 25:
                _key(pygame.K_n)
            elif k == 40:
                _key(pygame.K_ESCAPE)
            elif k == 45:
                _key(pygame.K_y)
        elif k == 0:
            _key(pygame.K_RIGHT)  # run 2: hold the right arrow key

    runs_started = [0]

    class Counting(Session):
        def _one_run(self, m, act, base_meta):
            runs_started[0] += 1
            return super()._one_run(m, act, base_meta)

    opts = SessionOptions(tmp_path, "S01", input_kind="keyboard", headless=True,
                          stop_after_runs=2, on_step=on_step, log=lambda s: None)
    assert Counting(spec, opts).run() == ExitCode.RESUMABLE
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    r1, r2 = m["runs"]
    assert (r1["status"], r1["n_samples"]) == ("aborted", 46)  # Y seen at step 46
    run = rf.read_run(tmp_path / "S01" / r1["file"])
    assert run.status == "aborted" and "Esc" in run.meta["status_reason"]
    assert r2["status"] == "complete" and r2["phase"] == "familiarisation"  # repeated
    run2 = rf.read_run(tmp_path / "S01" / r2["file"])
    assert run2.meta["input"]["kind"] == "keyboard" and run2["u"][-1] > 0.99  # key held
