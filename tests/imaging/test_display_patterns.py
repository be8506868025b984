"""Display patterns: exact display size, symmetric about the centre, named errors."""

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.display_patterns import (
    PATTERNS,
    centre_cross,
    dot_grid_px,
    dots,
    edge_markers,
    render_pattern,
)

W, H = 1920, 1200


@pytest.mark.parametrize("name", PATTERNS)
def test_every_pattern_has_the_display_size(name):
    frame = render_pattern(name, W, H, bit_depth=8)
    assert frame.shape == (H, W) and frame.dtype == np.uint8
    assert (frame.max() == 255) == (name != "none")
    assert render_pattern(name, W, H, bit_depth=10).dtype == np.uint16


def test_dot_grid_is_centred_and_includes_the_centre():
    grid = dot_grid_px(W, H, columns=9, rows=7, margin_frac=0.1)
    assert grid.shape == (63, 2)
    assert np.all(grid == np.round(grid))
    centre = np.array([(W - 1) / 2, (H - 1) / 2])
    np.testing.assert_allclose(grid.mean(axis=0), centre, atol=0.5)
    assert np.min(np.linalg.norm(grid - centre, axis=1)) <= 0.71
    assert grid[:, 0].min() == pytest.approx(0.1 * (W - 1), abs=1)


def test_dots_light_discs_at_the_centres():
    grid = dot_grid_px(W, H, 3, 3)
    frame = dots(W, H, grid, radius_px=2)
    x, y = grid.astype(int).T
    assert np.all(frame[y, x] == 255)
    assert np.count_nonzero(frame) == 9 * 13  # a radius-2 disc has 13 pixels


def test_cross_and_edge_markers_sit_where_the_operator_looks():
    cross = centre_cross(W, H, thickness_px=1)
    assert np.all(cross[H // 2, :] == 255) and np.all(cross[:, W // 2] == 255)
    assert np.count_nonzero(cross) == W + H - 1
    edges = edge_markers(W, H)
    assert edges[0, 0] == edges[H - 1, W - 1] == 255 and edges[H // 2, W // 2] == 0


def test_unknown_pattern_names_the_choices():
    with pytest.raises(RetinaError, match="centre cross"):
        render_pattern("spiral", W, H)
    with pytest.raises(RetinaError, match="positive size"):
        render_pattern("grid", 0, H)
