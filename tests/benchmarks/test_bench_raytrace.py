"""Spot diagram of the 5-lens facility: the vectorised tracer beside a per-ray Python loop.

3 wavelengths x 4 screen heights x 1027 hexapolar pupil samples (18 rings) = 12 324 rays. The
loop baseline traces a 60-ray subset of the same aimed rays one ray at a time; its time scaled
to the whole bundle is in extra_info["scaled_full_bundle_s"], beside the vectorised trace.
"""

import numpy as np
import pytest

from retina_gui.core.design.analysis import FRAUNHOFER_NM, ObjectSpec, aimed_rays
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    TABLE_SCREEN_MM,
    build_facility,
    facility_spots,
    load_design,
)
from retina_gui.core.design.tracer import Rays, hexapolar, trace

RINGS = 18
SUBSET = 60


@pytest.fixture(scope="module")
def model():
    return build_facility(load_design(DESIGN_DIR / "retina-final.toml"), 25.0, 2.8)


@pytest.fixture(scope="module")
def starts(model):
    rays, _ = aimed_rays(model.system, ObjectSpec(TABLE_SCREEN_MM, 0.0), hexapolar(RINGS).points)
    return rays


def test_bench_spot_diagram_with_ray_aiming(benchmark, model):
    spots = benchmark(facility_spots, model, TABLE_SCREEN_MM, hexapolar(RINGS))
    assert spots.xy_mm.shape == (4, 3, 1 + 3 * RINGS * (RINGS + 1), 2)


def test_bench_trace_vectorised(benchmark, model, starts):
    rays = benchmark(trace, model.system, starts, FRAUNHOFER_NM)
    assert rays.valid.mean() > 0.9
    benchmark.extra_info["rays"] = len(rays.valid)


def test_bench_trace_per_ray_loop(benchmark, model, starts):
    picks = np.linspace(0, len(starts.valid) - 1, SUBSET).astype(int)
    singles = [
        Rays(starts.position[[i]], starts.direction[[i]], starts.wavelength[[i]], np.ones(1, bool))
        for i in picks
    ]

    def loop():
        return [trace(model.system, ray, FRAUNHOFER_NM).position[0] for ray in singles]

    positions = np.array(benchmark(loop))
    np.testing.assert_allclose(
        positions, trace(model.system, starts, FRAUNHOFER_NM).position[picks], atol=1e-12
    )
    benchmark.extra_info["subset_rays"] = SUBSET
    if benchmark.stats is not None:  # None under --benchmark-disable
        benchmark.extra_info["scaled_full_bundle_s"] = (
            benchmark.stats.stats.mean * len(starts.valid) / SUBSET
        )
