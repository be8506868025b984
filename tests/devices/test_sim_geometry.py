"""The twin's geometry: the rendered image agrees with the truth map, which behaves like optics."""

from pathlib import Path

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth

from .conftest import lit_frame, second_moment, weighted_centroids

# well separated screen pixels across the field (x, y)
FIELD = np.array([[960, 600], [400, 250], [1520, 260], [410, 950], [1510, 940], [960, 200],
                  [960, 1000], [320, 600], [1600, 600]])  # fmt: skip


def test_single_lit_pixel_lands_where_truth_says(sim_bench):
    sim_bench.show(lit_frame(sim_bench, FIELD))
    expected = truth.screen_to_camera(sim_bench, FIELD.astype(float))
    dark = sim_bench.camera.preset.noise.dark_level_dn
    # 8 frames: the traced twin's spots there are 1-5 px sigma, their centroid noise ~0.01 px
    frames = [sim_bench.camera.grab().data.astype(np.float64) for _ in range(8)]
    # windows of 4 sigma of the widest spot (4.8 px near a corner): a narrower one, off the
    # spot's centre by up to half a pixel, truncates it and biases the centroid
    offset = weighted_centroids(np.mean(frames, axis=0), expected, dark, half=20) - expected
    common = offset.mean(axis=0)  # the frames' LoS jitter, averaged over 4 frames (~0.01 px)
    error = np.hypot(*(offset - common).T)
    assert np.hypot(*common) < 0.05
    assert np.median(error) < 0.01
    assert error.max() < 0.02


def test_truth_round_trip_is_exact(sim_bench):
    rng = np.random.default_rng(0)
    screen = rng.uniform([0, 0], [1919, 1199], (500, 2))
    back = truth.camera_to_screen(sim_bench, truth.screen_to_camera(sim_bench, screen))
    assert np.abs(back - screen).max() < 1e-6


def test_two_lens_facility_inverts_single_lens_does_not():
    corners = np.array([[0.0, 0.0], [1919.0, 1199.0]])
    two = truth.screen_to_camera(load_bench("sim", seed=2), corners)
    one = truth.screen_to_camera(load_bench("sim-single-lens", seed=2), corners)
    assert np.all(two[0] > two[1])  # screen top-left is seen bottom-right: rotated 180 deg
    assert np.all(one[0] < one[1])  # upright


@pytest.mark.parametrize("profile", ["sim", "sim-50mm"])
def test_screen_short_side_fills_sensor_short_side(profile):
    bench = load_bench(profile, seed=4)
    top, bottom = truth.screen_to_camera(bench, np.array([[959.5, -0.5], [959.5, 1199.5]]))
    # the screen's short side less the margin off each edge fills the sensor's short side
    margin, h = bench.settings["coverage_margin_mm"], 1200 * 0.0096
    assert margin == pytest.approx(0.25, abs=0.01)
    filled = np.hypot(*(top - bottom)) * (h - 2 * margin) / h
    assert abs(filled / bench.camera.height - 1.0) < 0.02


def _poly_design(xy, degree):
    x, y = xy.T
    return np.column_stack([x**i * y**j for i in range(degree + 1) for j in range(degree + 1 - i)])


@pytest.mark.parametrize("seed", [1, 7])
def test_map_is_smooth_polynomial_of_degree_5(seed):
    """The calibration's premise: a degree-5 polynomial fits the true map to well below 5 arcsec
    (what it leaves is the mid-frequency ripple, test_sim_error_budget)."""
    bench = load_bench("sim", seed=seed)
    grid = np.stack(np.meshgrid(np.linspace(0, 1919, 60), np.linspace(0, 1199, 40)), -1)
    screen = grid.reshape(-1, 2)
    camera = truth.screen_to_camera(bench, screen)
    seen = np.all((camera >= 0) & (camera <= [2047, 1535]), axis=1)
    norm = (screen[seen] - [959.5, 599.5]) / [959.5, 599.5]
    design = _poly_design(norm, 5)
    coeffs, *_ = np.linalg.lstsq(design, camera[seen], rcond=None)
    residual_px = np.hypot(*(design @ coeffs - camera[seen]).T)
    ifov_arcsec = bench.camera.preset.ifov_arcsec
    assert 27.5 < ifov_arcsec < 29.0  # the paper's 25 mm camera IFoV is ~28.5 arcsec
    assert np.percentile(residual_px, 99) * ifov_arcsec < 2.0


@pytest.mark.parametrize("seed", range(6))
def test_facility_distortion_is_screen_pixels_at_the_edge(seed):
    """Beyond what an affine map absorbs, the facility bends LoS by pixels of the screen."""
    bench = load_bench("sim", seed=seed)
    grid = np.stack(np.meshgrid(np.linspace(0, 1919, 40), np.linspace(0, 1199, 25)), -1)
    screen = grid.reshape(-1, 2)
    los = truth.screen_to_camera_los(bench, screen)[:, :2]
    design = _poly_design((screen - [959.5, 599.5]) / [959.5, 599.5], 1)
    coeffs, *_ = np.linalg.lstsq(design, los, rcond=None)
    screen_pixel_rad = np.hypot(*(los[1] - los[0])) / (screen[1, 0] - screen[0, 0])
    residual = np.hypot(*(design @ coeffs - los).T) / screen_pixel_rad
    assert residual.max() > 1.0


def test_hidden_errors_within_stated_ranges():
    for seed in range(5):
        e = truth.hidden_errors(load_bench("sim", seed=seed))
        assert abs(e["screen_rotation_deg"]) <= 1.0
        assert max(map(abs, e["relay_decentre_mm"] + e["collimator_decentre_mm"])) <= 0.5
        assert max(map(abs, e["camera_rotation_deg"])) <= 0.5
        assert max(map(abs, e["placement_mm"].values())) < 0.5
        assert 0.5 < np.hypot(*e["thermal_arcsec_per_c"]) <= 4.0 + 1e-9


def test_relay_off_its_target_defocuses_and_rescales(sim_bench):
    point = np.array([[960, 600]])
    edge = np.array([[300.0, 200.0]])
    dark = sim_bench.camera.preset.noise.dark_level_dn
    relay = sim_bench.stages["relay"]
    moments, scales = [], []
    for offset in (0.0, 1.0, 2.0):
        relay.move_to(sim_bench.settings["paraxial_targets_mm"]["relay"] + offset)
        relay.wait()
        sim_bench.show(lit_frame(sim_bench, point))
        where = truth.screen_to_camera(sim_bench, point.astype(float))[0]
        moments.append(second_moment(sim_bench.camera.grab().data, where, dark))
        scales.append(np.hypot(*(truth.screen_to_camera(sim_bench, edge)[0] - where)))
    assert moments[0] < moments[1] < moments[2]
    assert moments[2] > 4 * moments[0]
    relay.move_by(3.0)  # 5 mm off: the image visibly shrinks (by the traced optics: ~4.6 %)
    relay.wait()
    where = truth.screen_to_camera(sim_bench, point.astype(float))[0]
    far = np.hypot(*(truth.screen_to_camera(sim_bench, edge)[0] - where))
    assert far / scales[0] < 0.97


def test_thermal_drift_follows_probe_temperature(tmp_path):
    profile = tmp_path / "drift.toml"
    text = Path(load_bench("sim").profile_path).read_text()
    text = text.replace("celsius = 22.0", "celsius = 22.0\ndrift_amplitude_c = 2.0")
    text = text.replace('clock = "realtime"', 'clock = "manual"')
    profile.write_text(text)
    bench = load_bench(str(profile), seed=5)
    from hardware.sim import sim_clock

    point = np.array([[960.0, 600.0]])
    before = truth.screen_to_camera_los(bench, point)[0]
    t0 = bench.probe.read().celsius
    sim_clock(bench).advance(86400 / 4)  # a quarter of the daily cycle: +2 deg C
    t1 = bench.probe.read().celsius
    after = truth.screen_to_camera_los(bench, point)[0]
    shift_arcsec = np.degrees(np.hypot(*(after - before)[:2])) * 3600
    rate = np.hypot(*truth.hidden_errors(bench)["thermal_arcsec_per_c"])
    assert t1 - t0 == pytest.approx(2.0, abs=0.01)
    assert shift_arcsec == pytest.approx(rate * 2.0, rel=0.05)


def test_three_lit_neighbours_centroid_is_their_flux_weighted_truth(sim_bench):
    """The sub-pixel compensation's premise: partial intensities move the spot between pixels."""
    groups = np.array([[960, 600], [961, 600], [960, 601]]), np.array([[500, 300], [499, 301]])
    levels = np.array([255, 170, 110]), np.array([255, 200])
    frame = np.zeros((1200, 1920), np.uint8)
    for pixels, dn in zip(groups, levels, strict=True):
        frame[pixels[:, 1], pixels[:, 0]] = dn
    reference = np.array([[1400, 900]])  # a lone pixel: the frames' common jitter
    frame[reference[:, 1], reference[:, 0]] = 255
    sim_bench.show(frame)
    gamma = truth.hidden_errors(sim_bench)["display_gamma"]
    expected = []
    for pixels, dn in zip(groups, levels, strict=True):
        # the panel's true curve and each pixel's own emission weigh the split
        weights = (dn / 255.0) ** gamma * truth.emission(sim_bench, pixels.astype(float))
        cams = truth.screen_to_camera(sim_bench, pixels.astype(float))
        expected.append(weights @ cams / weights.sum())
        assert np.hypot(*(expected[-1] - cams[0])) > 0.3  # well away from the brightest pixel
    expected.append(truth.screen_to_camera(sim_bench, reference.astype(float))[0])
    dark = sim_bench.camera.preset.noise.dark_level_dn
    # 8 frames: the traced twin's spots there are 1-5 px sigma, their centroid noise ~0.01 px
    frames = [sim_bench.camera.grab().data.astype(np.float64) for _ in range(8)]
    offset = weighted_centroids(np.mean(frames, axis=0), np.array(expected), dark) - expected
    assert np.hypot(*(offset[:2] - offset[2]).T).max() < 0.02


@pytest.mark.parametrize("seed", [3, 9])
def test_dot_grid_centroids_fit_a_polynomial_to_well_under_5_arcsec(seed):
    """The calibration's premise: measured centroids of a sparse dot grid follow a smooth map."""
    bench = load_bench("sim", seed=seed)
    xs, ys = np.meshgrid(np.arange(40, 1920, 48), np.arange(30, 1200, 48))
    dots = np.column_stack([xs.ravel(), ys.ravel()])
    where = truth.screen_to_camera(bench, dots.astype(float))
    inside = np.all((where > 15) & (where < [2048 - 16, 1536 - 16]), axis=1)
    dots, where = dots[inside], where[inside]
    bench.show(lit_frame(bench, dots))
    dark = bench.camera.preset.noise.dark_level_dn
    measured = weighted_centroids(bench.camera.grab().data, where, dark)
    norm = (dots - [959.5, 599.5]) / [959.5, 599.5]
    design = _poly_design(norm, 5)
    coeffs, *_ = np.linalg.lstsq(design, measured, rcond=None)
    residual_arcsec = np.hypot(*(design @ coeffs - measured).T) * bench.camera.preset.ifov_arcsec
    assert len(dots) > 500
    assert np.percentile(residual_arcsec, 99) < 2.0


def test_true_camera_differs_from_its_preset_by_less_than_a_tenth_of_a_pixel():
    import cv2

    for seed in range(4):
        bench = load_bench("sim", seed=seed)
        grid = np.stack(np.meshgrid(np.linspace(200, 1700, 16), np.linspace(100, 1100, 11)), -1)
        screen = grid.reshape(-1, 2)
        los = truth.screen_to_camera_los(bench, screen)
        preset = bench.camera.intrinsics
        seen_by_preset, _ = cv2.projectPoints(
            los.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), preset.camera_matrix,
            preset.dist_coeffs,
        )  # fmt: skip
        gap = np.hypot(*(seen_by_preset.reshape(-1, 2) - truth.screen_to_camera(bench, screen)).T)
        assert 0.0 < gap.max() < 0.1
