"""Simulated bench rendering speed: a dense camera frame beside a bare cv2.remap of the same frame.

The dense path (remap + two field blurs + noise + ADC) renders the 2048 x 1536 camera image of a
full 1920 x 1200 display frame; the baseline is cv2.remap alone with the same precomputed maps.
The sparse path renders 500 lit screen pixels exactly, batched, beside 50 of them rendered one at a
time (the per-point loop; multiply its time by 10).
"""

import cv2
import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim.render import render_sparse


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=1)
    rng = np.random.default_rng(0)
    bench.show(rng.integers(0, 256, (1200, 1920), dtype=np.uint8))
    bench.camera.set_exposure(500.0)
    bench.camera.grab()  # builds the maps once
    return bench


@pytest.mark.benchmark(group="sim-dense")
def test_dense_camera_frame(benchmark, bench):
    frame = benchmark(bench.camera.grab)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean
    assert frame.data.shape == (1536, 2048) and frame.data.dtype == np.uint16


@pytest.mark.benchmark(group="sim-dense")
def test_bare_remap_baseline(benchmark, bench):
    maps = bench.camera._twin._maps[1]
    radiance = bench.display.current_frame().astype(np.float32)
    out = benchmark(cv2.remap, radiance, maps.map_x, maps.map_y, cv2.INTER_LINEAR)
    assert out.shape == (1536, 2048)


@pytest.fixture(scope="module")
def sparse_bench():
    bench = load_bench("sim", seed=1)
    rng = np.random.default_rng(1)
    frame = np.zeros((1200, 1920), np.uint8)
    frame[rng.integers(100, 1100, 500), rng.integers(300, 1600, 500)] = 255
    bench.show(frame)
    return bench


@pytest.mark.benchmark(group="sim-sparse")
def test_sparse_500_points(benchmark, sparse_bench):
    out = benchmark(sparse_bench.camera.grab)
    assert out.data.max() > 1000


@pytest.mark.benchmark(group="sim-sparse")
def test_sparse_per_point_loop_baseline(benchmark, sparse_bench):
    """The same 500 footprints rendered one point at a time (the unbatched way)."""
    model = sparse_bench.camera._twin.model()
    rows, cols = np.nonzero(sparse_bench.display.current_frame())
    points = np.column_stack([cols, rows]).astype(float)
    rates = np.full(len(points), 14.0)

    def per_point():
        return sum(render_sparse(model, points[i : i + 1], rates[i : i + 1]) for i in range(50))

    image = benchmark.pedantic(per_point, rounds=3, iterations=1)
    benchmark.extra_info["points"] = 50  # scale by 10 for the 500 of the batched run
    assert image.sum() > 0
