"""A cursor or target out of view: a triangle at the window edge on the side it left,
filled for the cursor, hollow for the target; none while both are in view."""

import numpy as np
import pytest

from experiment.display import COLOURS, Renderer
from experiment.inputs import prepare_sdl_environment

import pygame  # a hard dependency: a broken SDL install must fail, not skip


@pytest.fixture(scope="module")
def pg():
    prepare_sdl_environment(headless=True)
    pygame.display.init()
    yield pygame


def _px(surface, colour):
    a = pygame.surfarray.array3d(surface)
    return np.argwhere(np.all(a == np.asarray(colour), axis=-1))


@pytest.mark.parametrize("orientation", ["up", "right"])
def test_edge_markers_show_where_cursor_and_target_left(pg, orientation):
    r = Renderer((400, 300), px_per_inch=40.0, orientation=orientation)
    lo, hi = r.visible_range()
    s = pygame.Surface((400, 300))
    preview = np.zeros(5)
    r.draw_tracking(s, "preview", preview, 100.0, 0.0)  # both at 0: in view
    near_edge = lambda p: (p[:, 0].max() >= 399 or p[:, 0].min() <= 0 or p[:, 1].min() <= 0
                           or p[:, 1].max() >= 299)
    assert not near_edge(_px(s, COLOURS["marker"]))
    r.draw_tracking(s, "preview", preview, 100.0, hi + 3.0)  # the cursor out on the + side
    p = _px(s, COLOURS["marker"])
    assert p.size and near_edge(p)
    if orientation == "up":  # + is to the right: the triangle touches the right edge only
        assert p[:, 0].max() == 399 and p[:, 0].min() > 300
    else:  # + is up: the triangle touches the top edge
        assert p[:, 1].min() == 0 and p[:, 1].max() < 100
    r.draw_tracking(s, "preview", preview + lo - 3.0, 100.0, 0.0)  # the target out on the − side
    t = _px(s, COLOURS["target"])
    if orientation == "up":
        assert t[:, 0].min() == 0
    else:
        assert t[:, 1].max() == 299
    r.draw_tracking(s, "compensatory", preview, 100.0, lo - 2.0)  # the error out of view
    c = _px(s, COLOURS["marker"])
    assert c.size and near_edge(c)
