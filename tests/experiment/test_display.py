"""Display rendering on real pygame surfaces (SDL dummy driver): marker positions in px
from display inch, orientation, compensatory error display, text screens."""

import numpy as np
import pytest

from experiment.config import DisplayConfig
from experiment.display import COLOURS, Display, Renderer
from experiment.inputs import prepare_sdl_environment
from hoid.errors import ParameterError

import pygame  # a hard dependency: a broken SDL install must fail, not skip


@pytest.fixture(scope="module")
def pg():
    prepare_sdl_environment(headless=True)
    pygame.display.init()
    pygame.font.init()
    yield pygame


def _where(surface, colour):
    """Pixel coordinates (x, y) that have exactly ``colour``."""
    a = pygame.surfarray.array3d(surface)  # (w, h, 3)
    return np.argwhere(np.all(a == np.asarray(colour), axis=-1))


def test_preview_markers_at_display_inch_positions(pg):
    r = Renderer((400, 300), px_per_inch=40.0, orientation="up", time_scale_in_per_s=1.0)
    s = pygame.Surface((400, 300))
    fs = 100.0
    preview = 0.5 + 0.0 * np.arange(101)  # constant target 0.5 inch for 1 s ahead
    r.draw_tracking(s, "preview", preview, fs, x=-1.0)
    cx, cy = r.now_px  # (200, 246)
    marker = _where(s, COLOURS["marker"])
    # plant marker: filled disc centred at x = -1 inch -> 40 px left of centre
    assert np.allclose(marker.mean(axis=0), (cx - 40, cy), atol=0.6)
    target = _where(s, COLOURS["target"])
    # the trajectory is a vertical line at +0.5 inch (20 px right), from now up to
    # 1 s * 1 inch/s * 40 px/inch = 40 px above the marker row
    line = target[target[:, 0] == cx + 20]
    assert line[:, 1].min() <= cy - 39 and line[:, 1].max() >= cy - 1


def test_right_orientation_puts_time_on_x(pg):
    r = Renderer((400, 300), px_per_inch=40.0, orientation="right", time_scale_in_per_s=1.0)
    s = pygame.Surface((400, 300))
    r.draw_tracking(s, "preview", np.full(101, 0.25), 100.0, x=0.5)
    cx, cy = r.now_px
    m = _where(s, COLOURS["marker"]).mean(axis=0)
    assert np.allclose(m, (cx, cy - 20), atol=0.6)  # +0.5 inch is up on the screen
    t = _where(s, COLOURS["target"])
    row = t[t[:, 1] == cy - 10]  # target 0.25 inch = 10 px above the axis
    assert row[:, 0].max() >= cx + 39  # reaches 1 s ahead = 40 px to the right


def test_compensatory_shows_only_the_error(pg):
    r = Renderer((400, 300), px_per_inch=40.0)
    s = pygame.Surface((400, 300))
    # f_t = 1.0, x = 0.5: e = 0.5, marker at x - f_t = -0.5 inch from the centre
    r.draw_tracking(s, "compensatory", np.full(201, 1.0), 100.0, x=0.5)
    cx, cy = r.now_px
    assert np.allclose(_where(s, COLOURS["marker"]).mean(axis=0), (cx - 20, cy), atol=0.6)
    t = _where(s, COLOURS["target"])
    assert set(t[:, 0]) <= {cx - 1, cx, cx + 1}  # only the centre reference, no trajectory


def test_pursuit_draws_markers_without_trajectory(pg):
    r = Renderer((400, 300), px_per_inch=40.0)
    s = pygame.Surface((400, 300))
    r.draw_tracking(s, "pursuit", np.array([1.0]), 100.0, x=0.0)
    cx, cy = r.now_px
    t = _where(s, COLOURS["target"])
    assert np.allclose(t.mean(axis=0), (cx + 40, cy), atol=1.0)  # ring around f_t only
    assert t[:, 1].min() >= cy - r.marker_r - 3


def test_window_scale_from_physical_width_and_screens(pg):
    d = Display(DisplayConfig(width_px=640, height_px=400, screen_width_in=16.0,
                              refresh_hz=75.0))
    assert d.px_per_inch == 40.0 and d.refresh_hz == 75.0
    assert d.meta()["width_px"] == 640 and d.meta()["orientation"] == "up"
    assert d.meta()["vsync"] == "not offered"  # the dummy driver has no refresh to wait for
    d.message("Break", ["9:59 left"], footer="E ends the break")
    assert len(_where(d.surface, COLOURS["text"])) > 50  # text was drawn
    d.close()


def test_vsync_is_a_boolean_lab_setting(pg):
    d = Display(DisplayConfig(width_px=320, height_px=200, vsync=False))
    assert d.meta()["vsync"] == "off"
    d.close()
    with pytest.raises(ParameterError, match=r"\[display\] vsync=1 is invalid; allowed: true, false"):
        DisplayConfig(vsync=1)
