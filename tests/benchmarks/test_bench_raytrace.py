"""Spot diagrams of the 5-lens facility and design-search screening, beside baselines in one run.

The facility is retina-final with the 25 mm objective at f/2.8: 3 wavelengths x 4 screen heights,
rays aimed at the camera stop. Its spot diagram (the default quadrature, 4 rings x 32 arms, and
18 hexapolar rings) is timed alternately with one vectorised trace of the same aimed rays, the
least a spot diagram can cost (ratio_to_baseline); the per-ray Python loop is the tracer's own
baseline. BEFORE holds the previous implementation's figures (ddc5eec: finite-difference Newton
aiming, three traces per step, twelve traces per spot diagram), measured on this machine's one core
(taskset -c 0) in alternate runs with the current one; extra_info["before"] has them beside the
current figures. PREVIOUS holds the implementation this one replaced (ef26bd1: the same three
aiming passes with more numpy temporaries per surface, the refraction tables, paraxial matrix and
monomials rebuilt in every pass), measured the same way, in extra_info["previous"].
"""

import numpy as np
import pytest

from retina_gui.core.design.analysis import FRAUNHOFER_NM, ObjectSpec, aimed_rays
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    TABLE_SCREEN_MM,
    LensGroup,
    build_facility,
    facility_spots,
    load_design,
)
from retina_gui.core.design.search import SearchSpace, _evaluate, group_options, with_clear_gaps
from retina_gui.core.design.tracer import Rays, gauss_pupil, hexapolar, trace

RINGS = 18
SUBSET = 60
# ddc5eec on this machine (one core, shared with other work): the least wall and CPU time (ms)
# of 100 spot diagrams or traces, of 5 screenings
BEFORE = {
    "spot_diagram_default_ms": {"min_wall": 38.9, "min_cpu": 38.8, "ratio_to_trace": 13.2},
    "spot_diagram_hexapolar_18_ms": {"min_wall": 294.7, "min_cpu": 260.7},
    "screening_ms_per_candidate": {"min_wall": 91.6, "min_cpu": 59.4},
}
# ef26bd1 on this machine (taskset -c 0, shared): the least wall and CPU time (ms) over three
# runs of 500 spot diagrams (62 with hexapolar rings), alternating with the current code's
PREVIOUS = {
    "spot_diagram_default_ms": {"min_wall": 4.90, "min_cpu": 4.90},
    "spot_diagram_hexapolar_18_ms": {"min_wall": 28.3, "min_cpu": 23.9},
}
TARGETS = {"spot_diagram_default_ms": 5.0, "screening_candidates_per_minute": 1000}
PARTS = ("AC508-100-A", "AC508-150-A", "AC508-250-A", "AC508-300-A")


@pytest.fixture(scope="module")
def model():
    return build_facility(load_design(DESIGN_DIR / "retina-final.toml"), 25.0, 2.8)


def _starts(model, pupil):
    return aimed_rays(model.system, ObjectSpec(TABLE_SCREEN_MM, 0.0), pupil.points)[0]


def _record(benchmark, key: str, seconds: float | None) -> None:
    if seconds is not None:
        benchmark.extra_info["before"] = {key: BEFORE[key]}
        if key in PREVIOUS:
            benchmark.extra_info["previous"] = {key: PREVIOUS[key]}
        benchmark.extra_info["now_min_wall_ms"] = seconds * 1e3


@pytest.mark.parametrize(
    "pupil, key",
    [
        (gauss_pupil(), "spot_diagram_default_ms"),
        (hexapolar(RINGS), "spot_diagram_hexapolar_18_ms"),
    ],
    ids=["default-quadrature", "hexapolar-18"],
)
def test_bench_spot_diagram_with_ray_aiming(benchmark, ratio_to_baseline, model, pupil, key):
    starts = _starts(model, pupil)
    spots = benchmark(facility_spots, model, TABLE_SCREEN_MM, pupil)
    assert spots.xy_mm.shape == (4, 3, len(pupil.weights), 2)
    ratio_to_baseline(
        lambda: facility_spots(model, TABLE_SCREEN_MM, pupil),
        lambda: trace(model.system, starts, FRAUNHOFER_NM),
        "one trace of the aimed rays",
        rounds=30 if key == "spot_diagram_default_ms" else 8,
    )
    _record(benchmark, key, benchmark.extra_info.get("min_s"))
    benchmark.extra_info["rays"] = len(starts.valid)
    if key in TARGETS and "min_s" in benchmark.extra_info:
        benchmark.extra_info["target_ms"] = TARGETS[key]


def test_bench_screening_candidates_per_minute(benchmark, ratio_to_baseline, model):
    """Screening work items of the design search (a relay with the ideal collimator, or the
    ideal relay with a collimator, both objectives), timed beside one facility spot diagram."""
    catalog = load_catalog()
    space = SearchSpace(PARTS)
    relays = [with_clear_gaps(g, 2.0, catalog) for g in group_options(PARTS, 1, 3, True)]
    collimators = [with_clear_gaps(g, 2.0, catalog) for g in group_options(PARTS, 1, 2, True)]
    ideal_c, ideal_r = LensGroup(("IDEAL:86.8",)), LensGroup(("IDEAL:82.8",))
    tasks = [("pair", r, ideal_c, catalog, space) for r in relays]
    tasks = (tasks + [("pair", ideal_r, c, catalog, space) for c in collimators])[::16]

    def screen() -> list:
        return [_evaluate(task) for task in tasks]

    def spot_diagrams() -> list:  # as many as there are candidates: the ratio is per candidate
        return [facility_spots(model) for _ in tasks]

    found = benchmark.pedantic(screen, rounds=2, iterations=1)
    assert all(len(c.rms_um) == 8 for c in found)
    ratio_to_baseline(screen, spot_diagrams, "one facility spot diagram per candidate", rounds=4)
    seconds = benchmark.extra_info.get("min_s")
    if seconds is not None:
        per_candidate = seconds / len(tasks)
        _record(benchmark, "screening_ms_per_candidate", per_candidate)
        benchmark.extra_info["candidates"] = len(tasks)
        benchmark.extra_info["candidates_per_minute"] = 60 / per_candidate
        benchmark.extra_info["target_candidates_per_minute"] = TARGETS[
            "screening_candidates_per_minute"
        ]


def test_bench_trace_vectorised(benchmark, model):
    starts = _starts(model, hexapolar(RINGS))
    rays = benchmark(trace, model.system, starts, FRAUNHOFER_NM)
    assert rays.valid.mean() > 0.9
    benchmark.extra_info["rays"] = len(rays.valid)


def test_bench_trace_per_ray_loop(benchmark, model):
    starts = _starts(model, hexapolar(RINGS))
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
