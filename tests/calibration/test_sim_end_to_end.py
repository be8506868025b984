"""Calibration and compensation on the simulated bench, graded against the twin's truth."""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.calibration.error_model import fit_homography_model
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.calibration.statistics import angular_error_arcsec
from retina_gui.core.compensation.validation import validate_bench

SEEDS = (1, 2)
POINTS = 800

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs():
    """One bench and one calibration per seed (the 25 mm camera preset of the `sim` profile)."""
    result = {}
    for seed in SEEDS:
        bench = load_bench("sim", seed=seed)
        result[seed] = (bench, calibrate_bench(bench, profile="sim"))
    yield result
    for bench, _ in result.values():
        bench.close()


@pytest.fixture(scope="module")
def validations(runs):
    return {
        (seed, mode): validate_bench(bench, run.calibration, mode, POINTS)
        for seed, (bench, run) in runs.items()
        for mode in ("pixelic", "subpixel")
    }


@pytest.mark.parametrize("seed", SEEDS)
def test_calibration_residual_p99_within_five_arcsec(runs, seed):
    stats = runs[seed][1].calibration.statistics
    print(
        f"seed {seed}: calibration {stats['points']} points, degree {stats['degree']}, "
        f"residual {stats['residual_arcsec']}"
    )
    assert stats["points"] > 3000
    assert stats["residual_arcsec"]["p99"] <= 5.0  # paper: 99 % below 5 arcsec
    assert stats["residual_arcsec"]["p99"] < stats["camera_ifov_arcsec"]
    assert 27 < stats["camera_ifov_arcsec"] < 30  # 3.45 um / 25 mm
    assert stats["unmatched_dots"] < 0.01 * stats["points"]


@pytest.mark.parametrize("seed", SEEDS)
def test_fitted_model_matches_the_twin_truth_on_a_dense_grid(runs, seed):
    bench, run = runs[seed]
    calibration = run.calibration
    screen = calibration.screen
    calibrated = screen.pixels(run.los_screen)
    low, high = calibrated.min(axis=0) + 10, calibrated.max(axis=0) - 10
    x, y = np.meshgrid(np.linspace(low[0], high[0], 80), np.linspace(low[1], high[1], 60))
    grid = np.column_stack([x.ravel(), y.ravel()])
    true_px = truth.screen_to_camera(bench, grid)
    in_frame = np.all((true_px > 15) & (true_px < [2048 - 16, 1536 - 16]), axis=1)
    model_px = project_distorted(calibration.model.forward(screen.los(grid)), calibration.camera)
    error_px = np.linalg.norm(model_px - true_px, axis=1)[in_frame]
    error_arcsec = error_px * calibration.statistics["camera_ifov_arcsec"]
    print(
        f"seed {seed}: D vs truth on {in_frame.sum()} grid points: p50 "
        f"{np.median(error_px):.4f} px, p99 {np.percentile(error_px, 99):.4f} px "
        f"({np.percentile(error_arcsec, 99):.2f} arcsec)"
    )
    assert in_frame.sum() > 2500
    assert np.percentile(error_arcsec, 99) < 3.0
    # the inverse model takes the true camera position back to the screen point
    back = screen.pixels(
        calibration.model.inverse(camera_los(true_px[in_frame], calibration.camera))
    )
    assert np.percentile(np.linalg.norm(back - grid[in_frame], axis=1), 99) < 0.1


@pytest.mark.parametrize("seed", SEEDS)
def test_pixelic_compensation_within_the_screen_ifov(validations, seed):
    stats = validations[(seed, "pixelic")].statistics
    print(f"seed {seed}: pixelic {stats['points']} points {stats['error_arcsec']}")
    assert stats["points"] > 0.8 * POINTS
    assert stats["error_arcsec"]["p99"] <= stats["screen_ifov_arcsec"]
    assert 30 < stats["screen_ifov_arcsec"] < 42


@pytest.mark.parametrize("seed", SEEDS)
def test_subpixel_compensation_p99_within_six_arcsec(validations, seed):
    stats = validations[(seed, "subpixel")].statistics
    print(f"seed {seed}: subpixel {stats['points']} points {stats['error_arcsec']}")
    assert stats["points"] > 0.8 * POINTS
    assert stats["error_arcsec"]["p99"] <= 6.0  # paper: 99 % below 8 arcsec
    pixelic = validations[(seed, "pixelic")].statistics
    assert stats["error_arcsec"]["p95"] < 0.25 * pixelic["error_arcsec"]["p95"]


def test_homography_model_cannot_follow_the_facility_distortion(runs):
    run = runs[SEEDS[0]][1]
    homography = fit_homography_model(run.los_screen, run.los_camera)
    residual = angular_error_arcsec(homography.inverse(run.los_camera), run.los_screen)
    assert np.percentile(residual, 99) > 5 * run.calibration.statistics["residual_arcsec"]["p99"]


def test_downstream_correction_of_an_uncompensated_display(runs):
    bench, run = runs[SEEDS[0]]
    stats = validate_bench(bench, run.calibration, "downstream", 400).statistics
    print(f"seed {SEEDS[0]}: downstream {stats['points']} points {stats['error_arcsec']}")
    assert stats["points"] > 300
    assert stats["error_arcsec"]["p99"] <= 6.0


def test_uncompensated_display_shows_the_facility_errors(runs):
    bench, run = runs[SEEDS[0]]
    stats = validate_bench(bench, run.calibration, "none", 300).statistics
    assert stats["error_arcsec"]["p50"] > 10 * stats["screen_ifov_arcsec"]


def test_calibration_of_another_seed_gives_far_larger_errors(runs, validations):
    other_bench = runs[SEEDS[1]][0]
    foreign = runs[SEEDS[0]][1].calibration
    stats = validate_bench(other_bench, foreign, "subpixel", 300).statistics
    own = validations[(SEEDS[1], "subpixel")].statistics
    print(f"calibration of seed {SEEDS[0]} on seed {SEEDS[1]}: {stats['error_arcsec']}")
    assert stats["error_arcsec"]["p50"] > 20 * own["error_arcsec"]["p99"]
    assert stats["error_arcsec"]["p50"] > stats["screen_ifov_arcsec"]


@pytest.mark.parametrize(
    ("profile", "ifov_arcsec"), [("sim-50mm", 14.2), ("sim-single-lens", 28.5)]
)
def test_other_facilities_calibrate_and_compensate(profile, ifov_arcsec):
    bench = load_bench(profile, seed=3)
    try:
        run = calibrate_bench(bench, profile=profile)
        stats = run.calibration.statistics
        validated = validate_bench(bench, run.calibration, "subpixel", 300).statistics
    finally:
        bench.close()
    print(
        f"{profile}: calibration p99 {stats['residual_arcsec']['p99']:.2f}, "
        f"sub-pixel p99 {validated['error_arcsec']['p99']:.2f} arcsec"
    )
    assert np.isclose(stats["camera_ifov_arcsec"], ifov_arcsec, rtol=0.01)
    assert stats["residual_arcsec"]["p99"] <= 5.0
    assert validated["error_arcsec"]["p99"] <= 6.0
    # the single-lens facility shows the screen upright: K_s keeps a positive focal length
    assert (run.calibration.screen.focal_px > 0) == (profile == "sim-single-lens")
