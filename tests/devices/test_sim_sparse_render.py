"""The twin's sparse render: wide spots added a block at a time equal np.bincount's sums."""

import numpy as np

from hardware.sim import render, truth
from retina_gui.core.imaging.display_patterns import render_pattern


def test_blocks_sum_each_pixel_as_bincount_does():
    rng = np.random.default_rng(0)
    size, n, reach = (320, 240), 400, 20
    # overlapping spots, some cut by the sensor's edge, some wholly off it
    centre = np.column_stack([rng.uniform(-30, 350, n), rng.uniform(-30, 270, n)])
    centre[:40] = rng.uniform(-2000, 2000, (40, 2))  # far off the sensor on every side
    width, sigma = rng.uniform(1.5, 2.5, (n, 2)), rng.uniform(2, 4, n)
    rate = rng.uniform(0.1, 3, n)
    flat, values = render._footprints(size, centre, width, sigma, rate, reach)
    expected = np.bincount(flat, weights=values, minlength=size[0] * size[1])
    blocks = render._footprint_blocks(size, centre, width, sigma, rate, reach)
    assert blocks.shape == (size[1], size[0]) and blocks.sum() > 0
    np.testing.assert_array_equal(blocks.ravel(), expected)


def test_a_defocused_dot_grid_renders_as_before(sim_bench, monkeypatch):
    display, relay = sim_bench.display, sim_bench.stages["relay"]
    relay.move_by(4.0)  # the relay 4 mm off its target: spots of ~12 px sigma
    relay.wait()
    frame = render_pattern("dots", display.width, display.height, display.bit_depth)
    lit = np.argwhere(frame > 0)[:, ::-1].astype(np.float64)  # (x, y)
    model = truth._twin(sim_bench).model()
    rate = np.linspace(0.5, 2.0, len(lit))
    wide = 2 * render.SPARSE_REACH_SIGMA * truth.spot_sigma_px(sim_bench, lit).min()
    assert wide >= render.BLOCK_SIDE_PX  # added a block at a time
    blocks = render.render_sparse(model, lit, rate, np.array([0.3, -0.2]))
    monkeypatch.setattr(render, "BLOCK_SIDE_PX", 1 << 20)  # np.bincount of every footprint
    bincount = render.render_sparse(model, lit, rate, np.array([0.3, -0.2]))
    assert blocks.max() > 0
    np.testing.assert_array_equal(blocks, bincount)
