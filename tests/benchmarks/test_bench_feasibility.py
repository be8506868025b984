"""Feasibility map speed: the vectorised 401 x 401 x 73 map beside a per-cell Python loop."""

import math
import time

import numpy as np

from retina_gui.core.preliminary.feasibility import DEFAULT_LIMITS, feasibility_map, fov_range_deg

FOVS = fov_range_deg()
FULL_AXIS = np.linspace(20.0, 200.0, 401)
SMALL_AXIS = np.linspace(20.0, 200.0, 12)


def per_cell_loop(f_r_axis, f_c_axis, fovs, limits=DEFAULT_LIMITS):
    """The naive baseline: plain Python over cells and FoVs, same equations (section 4.1-4.2)."""
    classes = np.zeros((len(f_r_axis), len(f_c_axis)), dtype=np.int8)
    h, big_r_r, big_r_c = limits.pupil_mm / 2, limits.relay_radius_mm, limits.collimator_radius_mm
    for i, f_r in enumerate(f_r_axis):
        for j, f_c in enumerate(f_c_axis):
            broken = [False] * 4
            for fov in fovs:
                t = math.tan(math.radians(fov) / 2)
                m = -2 * f_c / limits.screen_height_mm * t
                s_sr, s_ri = f_r * (1 - 1 / m), f_r * (1 - m)
                k, gap = s_ri / f_c, s_ri + f_c
                crossing = (big_r_c * (k * h + t * gap) - big_r_r * h) / (
                    t * (big_r_r + k * big_r_c)
                )
                s = max(min(crossing, gap / k), 0.0)
                usage = max((s * t + h) / big_r_c, (k * h + t * abs(k * s - gap)) / big_r_r)
                broken[0] |= s_sr < limits.min_gap_mm
                broken[1] |= gap < limits.min_gap_mm
                broken[2] |= s_sr + gap > limits.rail_max_mm
                broken[3] |= usage > 1
            classes[i, j] = next((code + 1 for code, hit in enumerate(broken) if hit), 0)
    return classes


def test_vectorised_map_against_the_per_cell_loop(benchmark):
    start = time.perf_counter()
    expected = per_cell_loop(SMALL_AXIS, SMALL_AXIS, FOVS)
    loop_per_cell_s = (time.perf_counter() - start) / SMALL_AXIS.size**2
    assert np.array_equal(feasibility_map(SMALL_AXIS, SMALL_AXIS, FOVS).classes, expected)

    grid = benchmark.pedantic(
        feasibility_map, args=(FULL_AXIS, FULL_AXIS, FOVS), rounds=3, iterations=1
    )
    vector_per_cell_s = benchmark.stats.stats.min / FULL_AXIS.size**2
    benchmark.extra_info["cells"] = FULL_AXIS.size**2
    benchmark.extra_info["fov_samples"] = FOVS.size
    benchmark.extra_info["loop_per_cell_us"] = loop_per_cell_s * 1e6
    benchmark.extra_info["vector_per_cell_us"] = vector_per_cell_s * 1e6
    benchmark.extra_info["per_cell_speedup"] = loop_per_cell_s / vector_per_cell_s
    assert grid.classes.shape == (401, 401)
    assert grid.class_at(82.8, 86.8) == 0


def test_per_cell_loop_baseline(benchmark):
    classes = benchmark.pedantic(
        per_cell_loop, args=(SMALL_AXIS, SMALL_AXIS, FOVS), rounds=3, iterations=1
    )
    benchmark.extra_info["cells"] = SMALL_AXIS.size**2
    assert classes.shape == (12, 12)
