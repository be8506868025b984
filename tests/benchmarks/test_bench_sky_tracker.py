"""Reference star tracker speed per frame (identification + Wahba) on ideal cam-25mm frames of the
Hipparcos sky to Hp 6.5, beside the projection of the catalogue alone for the same attitudes
(the cone query and the camera model that each frame's truth needs), and beside the worst case:
a frame of random points, every triangle tried before it is left unsolved."""

import itertools

import numpy as np
import pytest
from sky_frames import hipparcos, ideal_frame

from hardware.presets import load_camera_preset
from retina_gui.core.hil.sky.attitudes import random_attitude
from retina_gui.core.hil.sky.field import field_stars
from retina_gui.core.hil.sky.tracker import StarTracker

FRAMES = 50


@pytest.fixture(scope="module")
def sky():
    intrinsics = load_camera_preset("cam-25mm").intrinsics
    catalogue = hipparcos(6.5)
    tracker = StarTracker(catalogue, intrinsics)
    rng = np.random.default_rng(3)
    attitudes = [random_attitude(17, k) for k in range(FRAMES)]
    frames = [ideal_frame(catalogue, a, intrinsics, rng) for a in attitudes]
    return catalogue, intrinsics, tracker, attitudes, frames


@pytest.mark.benchmark(group="sky-tracker")
def test_identification_and_wahba_per_frame(benchmark, sky):
    _, _, tracker, _, frames = sky
    cycle = itertools.cycle(frames)

    def solve_next():
        frame = next(cycle)
        return tracker.solve(frame.centroids_px, frame.brightness)

    benchmark.pedantic(solve_next, rounds=2 * FRAMES, iterations=1, warmup_rounds=1)
    benchmark.extra_info["ms_per_frame"] = 1e3 * benchmark.stats.stats.mean
    assert all(tracker.solve(f.centroids_px, f.brightness).solved for f in frames)


@pytest.mark.benchmark(group="sky-tracker")
def test_catalogue_projection_baseline(benchmark, sky):
    catalogue, intrinsics, _, attitudes, _ = sky
    cycle = itertools.cycle(attitudes)
    truth = benchmark.pedantic(
        lambda: field_stars(catalogue, next(cycle), intrinsics), rounds=2 * FRAMES, iterations=1
    )
    assert len(truth.rows) > 5


@pytest.mark.benchmark(group="sky-tracker")
def test_random_points_worst_case(benchmark, sky):
    _, intrinsics, tracker, _, _ = sky
    rng = np.random.default_rng(0)
    points = rng.uniform([0, 0], [intrinsics.width, intrinsics.height], (40, 2))
    solution = benchmark.pedantic(tracker.solve, args=(points,), rounds=3, iterations=1)
    assert not solution.solved
