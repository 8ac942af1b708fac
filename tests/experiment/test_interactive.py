"""An attended session on SDL's dummy video driver: the screens wait for keys (posted as a
researcher would press them), the joystick is calibrated with a real sweep, and a
calibration without a sweep is refused, never silently replaced."""

import json
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.__main__ import main
from experiment.calibrate import CalibrationRefused, measure
from experiment.inputs import prepare_sdl_environment
from experiment.session import Session, SessionOptions
from tests.experiment.lax import lax

import pygame  # a hard dependency: a broken SDL install must fail, not skip


@pytest.fixture
def stick():
    prepare_sdl_environment(headless=True)  # dummy video driver; the session is attended
    pygame.display.init()
    pygame.joystick.init()
    from experiment.virtual_joystick import VirtualJoystick

    vj = VirtualJoystick.attach(n_axes=1)
    yield vj
    vj.detach()
    if pygame.display.get_init():
        pygame.event.clear()


def _key(k):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode=""))


def _sweep_then_enter(vj, seconds=0.8):
    def go():
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < seconds:
            vj.set_axis(0, 0.05 + 0.85 * np.sin(2 * np.pi * t / 0.4))  # -0.80 .. 0.90
            time.sleep(0.01)
        vj.set_axis(0, 0.1)
        _key(pygame.K_RETURN)

    threading.Thread(target=go, daemon=True).start()


@pytest.mark.slow
def test_attended_session_screens_and_calibration(tmp_path, smoke_spec, stick):
    spec = replace(lax(smoke_spec.with_timing(run_in=0.2, measurement=0.6)), countdown_s=1.0)
    stick.set_axis(0, 0.1)
    seen = []

    def on_screen(name):
        seen.append(name)
        if name == "calibration-sweep":
            _sweep_then_enter(stick)
        elif name in ("instructions", "ready", "score", "calibration-rest"):
            _key(pygame.K_RETURN)

    opts = SessionOptions(tmp_path, "S01", input_kind="joystick", headless=False,
                          stop_after_runs=2, on_screen=on_screen, log=lambda s: None,
                          preflight=False)  # the pre-flight check: test_lab_session.py
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    cal = m["calibration"]
    # rest at 0.1 (int16 axis: within 1e-4); the sweep reached -0.80 .. 0.90 (dense sampling
    # of a 0.4 s sine: within 0.02 of its extremes)
    assert cal["method"] == "measured" and cal["refused"] == []
    assert cal["centre"] == pytest.approx(0.1, abs=1e-4)
    assert cal["min"] == pytest.approx(-0.80, abs=0.02) and cal["max"] == pytest.approx(0.90, abs=0.02)
    assert [r["status"] for r in m["runs"]] == ["complete", "complete"]
    run = rf.read_run(tmp_path / "S01" / m["runs"][1]["file"])
    assert run.meta["input"]["calibration"]["centre"] == cal["centre"]
    assert run.meta["display"]["rendered"] and run.meta["timing"]["frames"] > 0
    # instructions, the ready gate, a countdown before every run, the score after it
    assert seen[:4] == ["calibration-rest", "calibration-sweep", "instructions", "ready"]
    assert seen.count("countdown") == 2 and seen.count("score") == 2
    assert seen.count("ready") == 1  # the second run follows its score screen directly


@pytest.mark.slow
def test_calibration_without_sweep_is_refused_not_replaced(tmp_path, smoke_spec, stick):
    spec = smoke_spec.with_timing(run_in=0.2, measurement=0.3)
    stick.set_axis(0, 0.0)  # nobody moves the stick
    seen = []
    refusals = []

    def on_screen(name):
        seen.append(name)
        if name in ("calibration-rest", "calibration-sweep"):
            _key(pygame.K_RETURN)
        elif name == "calibration-refused":
            refusals.append(name)
            _key(pygame.K_r if len(refusals) == 1 else pygame.K_d)  # retry, then default
        elif name == "instructions":
            _key(pygame.K_RETURN)
        elif name == "ready":
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    opts = SessionOptions(tmp_path, "S02", input_kind="joystick", on_screen=on_screen,
                          log=lambda s: None, preflight=False)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE  # closed at the ready gate
    cal = json.loads((tmp_path / "S02" / "session.json").read_text())["calibration"]
    assert cal["method"] == "default (chosen after a refused sweep)"
    assert len(cal["refused"]) == 2 and "no sweep" in cal["refused"][0]
    assert (cal["centre"], cal["min"], cal["max"]) == (0.0, -1.0, 1.0)
    assert seen.count("calibration-refused") == 2
    with pytest.raises(CalibrationRefused, match=r"moved between \+0\.000 and \+0\.300"):
        measure(np.zeros(10), np.linspace(0, 0.3, 10))


@pytest.mark.slow
def test_calibrate_command_refuses_without_sweep(tmp_path, stick, capsys):
    stick.set_axis(0, 0.0)
    out = tmp_path / "cal.json"

    def researcher():  # Enter at rest, Enter without moving, then Q on the refusal
        for k in (pygame.K_RETURN, pygame.K_RETURN, pygame.K_q):
            time.sleep(0.8)
            _key(k)

    th = threading.Thread(target=researcher, daemon=True)
    th.start()
    assert main(["calibrate", "--out", str(out)]) == ExitCode.DATA
    th.join(5)
    assert "no sweep" in capsys.readouterr().err and not out.exists()
