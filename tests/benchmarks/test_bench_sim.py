"""Simulated bench rendering speed: a dense camera frame beside a bare cv2.remap of the same frame.

The dense path (remap + two field blurs + noise + ADC) renders the 2048 x 1536 camera image of a
full 1920 x 1200 display frame; the baseline is cv2.remap alone with the same precomputed maps.
The sparse path renders 500 lit screen pixels exactly.
"""

import cv2
import numpy as np
import pytest

from hardware.profile import load_bench


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=1)
    rng = np.random.default_rng(0)
    bench.display.show(rng.integers(0, 256, (1200, 1920), dtype=np.uint8))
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


@pytest.mark.benchmark(group="sim-sparse")
def test_sparse_500_points(benchmark):
    bench = load_bench("sim", seed=1)
    rng = np.random.default_rng(1)
    frame = np.zeros((1200, 1920), np.uint8)
    frame[rng.integers(100, 1100, 500), rng.integers(300, 1600, 500)] = 255
    bench.display.show(frame)
    out = benchmark(bench.camera.grab)
    assert out.data.max() > 1000
