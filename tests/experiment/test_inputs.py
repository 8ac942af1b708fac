"""Inputs: joystick calibration and dead zone, keyboard and mouse through pygame events,
local configuration."""

import numpy as np
import pytest

from hoid.errors import ParameterError

from experiment.calibrate import measure
from experiment.config import ConfigError, KeyboardConfig, MouseConfig, load_config
from experiment.inputs import Calibration, KeyboardInput, MouseInput, prepare_sdl_environment

import pygame  # a hard dependency: a broken SDL install must fail, not skip


def test_calibration_known_answers():
    c = measure(np.array([0.1, 0.1, 0.1]), np.array([-0.7, 0.3, 0.9]))
    assert (c.centre, c.minimum, c.maximum) == (pytest.approx(0.1), -0.7, 0.9)
    assert c.normalise(0.1) == pytest.approx(0.0)
    assert c.normalise(0.9) == pytest.approx(1.0)
    assert c.normalise(-0.7) == pytest.approx(-1.0)
    assert c.normalise(0.5) == pytest.approx(0.5)  # (0.5-0.1)/(0.9-0.1)
    assert c.normalise(-0.3) == pytest.approx(-0.5)  # (-0.3-0.1)/(0.1+0.7)
    assert c.normalise(2.0) == 1.0  # clipped at the end stop
    # dead zone 0.2: |c| <= 0.2 -> 0, else rescaled so full deflection stays 1
    assert c.normalise(0.2, dead_zone=0.2) == 0.0  # c = 0.125
    assert c.normalise(0.5, dead_zone=0.2) == pytest.approx((0.5 - 0.2) / 0.8)
    with pytest.raises(ParameterError, match="min < centre < max"):
        Calibration(0.5, 0.6, 1.0)


@pytest.fixture(scope="module")
def pg():
    prepare_sdl_environment(headless=True)
    pygame.display.init()
    pygame.display.set_mode((200, 100))
    yield pygame


def _post_and_feed(dev, *events):
    for e in events:
        pygame.event.post(e)
    for e in pygame.event.get():
        dev.handle_event(e)


def test_keyboard_level_follows_first_order_smoothing(pg):
    dev = KeyboardInput(KeyboardConfig(gain=2.0, tau=0.1))
    dev.start_run(condition=None, fs=100.0, seed=0)
    _post_and_feed(dev, pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
    us = [dev.read(np.zeros(1), 0.0)[0] for _ in range(10)]
    # level after n steps: 1 - exp(-n T_s/tau) = 1 - exp(-n/10)
    np.testing.assert_allclose(us, 2.0 * (1 - np.exp(-np.arange(1, 11) / 10)), rtol=1e-12)
    _post_and_feed(dev, pygame.event.Event(pygame.KEYUP, key=pygame.K_RIGHT),
                   pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT))
    for _ in range(500):
        u, raw = dev.read(np.zeros(1), 0.0)
    assert u == pytest.approx(-2.0) and raw == pytest.approx(-1.0)


def test_mouse_offset_in_inch(pg):
    dev = MouseInput(MouseConfig(gain=1.5), centre_px=(100, 50), px_per_inch=40.0)
    _post_and_feed(dev, pygame.event.Event(pygame.MOUSEMOTION, pos=(160, 20), rel=(0, 0),
                                           buttons=(0, 0, 0)))
    u, raw = dev.read(np.zeros(1), 0.0)
    assert raw == 60.0 and u == pytest.approx(1.5 * 60 / 40)
    vert = MouseInput(MouseConfig(), centre_px=(100, 50), px_per_inch=40.0, horizontal=False)
    _post_and_feed(vert, pygame.event.Event(pygame.MOUSEMOTION, pos=(0, 30), rel=(0, 0),
                                            buttons=(0, 0, 0)))
    assert vert.read(np.zeros(1), 0.0) == (pytest.approx(0.5), 20.0)  # screen up = positive


def test_local_config_file(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text('[display]\nwidth_px = 1920\nscreen_width_in = 24.0\norientation = "right"\n'
                 '[joystick]\naxis = 1\nsign = -1\ngain = 2.5\ndead_zone = 0.05\n')
    cfg = load_config(p)
    assert cfg.display.px_per_inch == 80.0 and cfg.display.orientation == "right"
    assert (cfg.joystick.axis, cfg.joystick.sign, cfg.joystick.gain) == (1, -1, 2.5)
    p.write_text("[joystick]\nsign = 2\n")
    with pytest.raises(ConfigError, match=r"\[joystick\] sign=2"):
        load_config(p)
    p.write_text("[display]\nwidht_px = 3\n")
    with pytest.raises(ConfigError, match="unknown key 'widht_px'"):
        load_config(p)
