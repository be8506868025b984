"""The twin's sparse render: footprints summed a chunk at a time, as in one pass, spot by spot."""

import numpy as np

from hardware.sim import render, truth
from retina_gui.core.imaging.display_patterns import render_pattern


def test_a_defocused_dot_grid_renders_the_same_in_any_number_of_chunks(sim_bench, monkeypatch):
    display, relay = sim_bench.display, sim_bench.stages["relay"]
    relay.move_by(4.0)  # the relay 4 mm off its target: spots of ~12 px sigma
    relay.wait()
    frame = render_pattern("dots", display.width, display.height, display.bit_depth)
    lit = np.argwhere(frame > 0)[:, ::-1].astype(np.float64)  # (x, y)
    model = truth._twin(sim_bench).model()
    rate = np.linspace(0.5, 2.0, len(lit))
    monkeypatch.setattr(render, "SPARSE_CHUNK", 1 << 40)  # every footprint in one np.add.at
    whole = render.render_sparse(model, lit, rate, np.array([0.3, -0.2]))
    monkeypatch.setattr(render, "SPARSE_CHUNK", 5000)  # a few spots per chunk (~110 x 110 px)
    canvas = render.SparseCanvas((sim_bench.camera.width, sim_bench.camera.height))
    render.render_sparse(model, lit[::-1], rate, canvas=canvas)  # another image in it first
    chunked = render.render_sparse(model, lit, rate, np.array([0.3, -0.2]), canvas=canvas)
    assert whole.max() > 0 and chunked is canvas.image
    np.testing.assert_array_equal(chunked, whole)


def test_each_spot_keeps_its_light_and_its_centre(sim_bench):
    """A lit pixel far from the others: its spot's light is the rate (the window holds all but
    < 1e-5 of it) and its centroid is where the truth map puts the pixel."""
    model = truth._twin(sim_bench).model()
    display = sim_bench.display
    lit = np.array([[display.width / 2, display.height / 2], [display.width * 0.3, 400.0]])
    image = render.render_sparse(model, lit, np.array([1.0, 2.0])).astype(np.float64)
    expected = truth.screen_to_camera(sim_bench, lit)
    rows, cols = np.indices(image.shape)
    sent = np.array([1.0, 2.0]) * model.transmission(lit)  # into the pupil
    for (x, y), rate in zip(expected, sent, strict=True):
        near = (np.abs(cols - x) < 60) & (np.abs(rows - y) < 60)
        light = image[near].sum()
        assert abs(light / rate - 1) < 1e-4
        centroid = np.array([(image * cols)[near].sum(), (image * rows)[near].sum()]) / light
        np.testing.assert_allclose(centroid, (x, y), atol=0.01)


def test_a_dark_screen_renders_no_light(sim_bench):
    model = truth._twin(sim_bench).model()
    image = render.render_sparse(model, np.zeros((0, 2)), np.zeros(0))
    camera = sim_bench.camera
    assert image.shape == (camera.height, camera.width) and image.dtype == np.float32
    assert not image.any()
