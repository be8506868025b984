"""The simulated camera while a stage moves: no grab waits for a rebuild; settled frames exact."""

import threading
from pathlib import Path

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim.facility import FacilityState
from hardware.sim.render import dense_maps, moved_maps

MOVE_MM = 1.5  # 0.75 s at the sim stages' 2 mm/s: 15 frames at 20 Hz


@pytest.fixture
def manual_profile(tmp_path):
    text = Path(load_bench("sim", seed=0).profile_path).read_text()
    path = tmp_path / "manual-clock.toml"
    path.write_text(text.replace('clock = "realtime"', 'clock = "manual"'))
    return str(path)


def _open(profile):
    bench = load_bench(profile, seed=2)
    bench.show(np.random.default_rng(0).integers(0, 256, (1200, 1920), dtype=np.uint8))
    bench.camera.set_exposure(500.0)
    bench.camera.grab()  # the exact maps of the starting state
    return bench


def test_no_grab_builds_exact_maps_while_a_stage_moves(manual_profile, monkeypatch):
    import hardware.sim.twin as twin_module

    bench = _open(manual_profile)
    relay, camera = bench.stages["relay"], bench.camera
    builds = []  # (thread name, state) of every exact map build

    def counting_dense_maps(model):
        builds.append((threading.current_thread().name, model.state))
        return dense_maps(model)

    monkeypatch.setattr(twin_module, "dense_maps", counting_dense_maps)
    relay.move_by(MOVE_MM)
    grabs = 0
    while relay.is_moving:
        camera.grab()
        grabs += 1
    frame_s = 1.0 / camera.frame_rate_hz
    assert grabs == pytest.approx(MOVE_MM / relay.speed_mm_s / frame_s, abs=1)
    grabbing = threading.current_thread().name
    # while moving, frames come from the newest exact maps moved to first order: the only exact
    # build is the settled state's, once, on a background thread (a rebuild per changed state,
    # the old way, would build on the grabbing thread for every frame)
    assert [name for name, _ in builds if name == grabbing] == []
    assert [state for _, state in builds] == [camera._twin.settled_state()]
    camera.grab()  # at rest: the exact maps of the settled state, already built
    assert len(builds) == 1
    bench.close()


def test_frame_after_the_move_equals_the_exact_path(manual_profile):
    moved, direct = _open(manual_profile), _open(manual_profile)
    moved.stages["relay"].move_by(MOVE_MM)
    grabs = 0
    while moved.stages["relay"].is_moving:
        moved.camera.grab()
        grabs += 1
    moved.stages["relay"].wait()
    direct.stages["relay"].move_by(MOVE_MM)
    direct.stages["relay"].wait()
    for _ in range(grabs):  # the same noise and jitter draws, all on exact maps
        direct.camera.grab()
    assert moved.camera._twin.state() == direct.camera._twin.state()
    np.testing.assert_array_equal(moved.camera.grab().data, direct.camera.grab().data)
    moved.close()
    direct.close()


def test_first_order_maps_follow_a_stage_move_to_a_small_fraction_of_a_pixel(manual_profile):
    bench = load_bench(manual_profile, seed=2)
    twin = bench.camera._twin
    start = twin.model()
    before = dense_maps(start)
    for role, delta_mm in (("relay", 2.0), ("screen", -2.0), ("collimator", 2.0)):
        state = FacilityState(
            tuple((r, p + delta_mm * (r == role)) for r, p in start.state.positions_mm),
            start.state.celsius,
        )
        exact = dense_maps(twin._model_of(state))
        approx = moved_maps(before, twin._model_of(state))
        error = np.hypot(approx.map_x - exact.map_x, approx.map_y - exact.map_y).max()
        stale = np.hypot(before.map_x - exact.map_x, before.map_y - exact.map_y).max()
        assert stale > 4.0  # screen px: the move shows
        assert error < 0.05 and error < stale / 100
        # the area follows the magnification; the vignetting, kept as it was, moves at the
        # corners of a traced lens by a few %
        change = np.abs(approx.area / np.maximum(exact.area, 1e-6) - 1.0)
        assert np.percentile(change, 99) < 0.02 and np.median(change) < 2e-3
    bench.close()


def test_settled_state_is_where_the_moves_end(manual_profile):
    bench = load_bench(manual_profile, seed=2)
    twin, relay = bench.camera._twin, bench.stages["relay"]
    target = relay.position_mm + MOVE_MM
    relay.move_to(target)
    assert dict(twin.settled_state().positions_mm)["relay"] == pytest.approx(target)
    assert dict(twin.state().positions_mm)["relay"] == pytest.approx(target - MOVE_MM)
    relay.wait()
    assert twin.settled_state() == twin.state()
    bench.close()
