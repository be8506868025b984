"""Simulated camera while a stage moves: the first-order maps of a new state beside a rebuild.

A moving stage changes the facility state on every frame. The twin moves its newest exact maps to
the new state with one affine fit (render.moved_maps); the baseline is the exact rebuild
(render.dense_maps) the camera needed per frame before.
"""

import pytest

from hardware.profile import load_bench
from hardware.sim.facility import FacilityState
from hardware.sim.render import dense_maps, moved_maps


@pytest.fixture(scope="module")
def states():
    twin = load_bench("sim", seed=1).camera._twin
    start = twin.model()
    moved = FacilityState(
        tuple((role, mm + 0.1 * (role == "relay")) for role, mm in start.state.positions_mm),
        start.state.celsius,
    )
    return dense_maps(start), twin._model_of(moved)


@pytest.mark.benchmark(group="sim-moving")
def test_first_order_maps_of_a_moved_stage(benchmark, states):
    maps, model = states
    moved = benchmark(moved_maps, maps, model)
    assert moved.map_x.shape == maps.map_x.shape


@pytest.mark.benchmark(group="sim-moving")
def test_exact_rebuild_baseline(benchmark, states):
    _, model = states
    exact = benchmark.pedantic(dense_maps, args=(model,), rounds=3, iterations=1)
    assert exact.map_x.shape == (1536, 2048)
