"""Alignment measurements on the simulated bench, graded by its truth and the paraxial model."""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.alignment import (
    AlignmentMeasurement,
    AlignmentTolerances,
    alignment_dots_px,
    chief_ray_slope,
    measure_alignment,
    predicted_magnification_error_pct,
    spot_sigma_px,
    stage_differences_mm,
)
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.design.configuration import evaluate
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.auto_exposure import saturation_dn
from retina_gui.core.imaging.display_patterns import dot_grid_px, dots
from retina_gui.ui.common.bench_design import bench_config


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=1)
    display = bench.display
    # over the screen box the design shows the camera, as the alignment panel shows them
    seen = visible_region(screen_camera_for_bench(bench), bench.camera.intrinsics)
    grid = alignment_dots_px(display.width, display.height, seen=seen)
    bench.show(dots(display.width, display.height, grid, bit_depth=display.bit_depth))
    bench.camera.set_exposure(3000)
    yield bench, grid
    bench.close()


def measure(bench, grid):
    frame = bench.camera.grab()
    return measure_alignment(
        frame.data,
        grid,
        screen_camera_for_bench(bench),
        bench.camera.intrinsics,
        saturation_dn=saturation_dn(frame.bit_depth),
    )


def move(bench, role, target_mm):
    stage = bench.stages[role]
    stage.move_to(target_mm)
    stage.wait()


def test_boresight_and_scale_match_the_twin_truth(bench):
    bench, grid = bench
    result = measure(bench, grid)
    # one dot near the screen's edge may fall off the sensor (the seed's mounting errors)
    assert result.shown_dots == 63 and result.matched_dots >= 62
    centre = np.array([[(bench.display.width - 1) / 2, (bench.display.height - 1) / 2]])
    k = bench.camera.intrinsics.camera_matrix
    true_offset = truth.screen_to_camera(bench, centre)[0] - k[:2, 2]
    # the similarity absorbs part of the facility distortion: agree to a pixel
    np.testing.assert_allclose(result.boresight_offset_px, true_offset, atol=1.0)
    assert result.residual_rms_px < 2.0
    assert result.spot_sigma_px > 0


def offset_measurement(bench, grid, role, delta_mm):
    """Measurements before and after moving one stage by delta_mm, and the predicted and
    measured change of the magnification error (%)."""
    targets = {name: stage.position_mm for name, stage in bench.stages.items()}
    before = measure(bench, grid)
    move(bench, role, targets[role] + delta_mm)
    try:
        after = measure(bench, grid)
        positions = {name: stage.position_mm for name, stage in bench.stages.items()}
    finally:
        move(bench, role, targets[role])
    report = evaluate(bench_config(bench))  # the design's equivalent lenses
    lenses = (float(report.collimator.focal_mm), float(report.relay.focal_mm))
    predicted = predicted_magnification_error_pct(
        positions, targets, *lenses, report.principal_offsets_mm()
    )
    return before, after, predicted, after.magnification_error_pct - before.magnification_error_pct


@pytest.mark.parametrize(
    ("role", "delta_mm", "rel"), [("relay", 2.0, 0.1), ("relay", -2.0, 0.1), ("screen", 2.0, 0.15)]
)
def test_a_known_stage_offset_gives_the_predicted_magnification_error(bench, role, delta_mm, rel):
    # the screen's 2 mm also changes the real lenses' distortion, which the paraxial prediction
    # leaves out: 11 % apart on seed 1
    before, after, predicted, measured = offset_measurement(*bench, role, delta_mm)
    assert abs(predicted) > 1.0  # 2 mm on the relay is 1-2 % (section 4.2's driver)
    assert np.sign(measured) == np.sign(predicted)
    assert measured == pytest.approx(predicted, rel=rel)
    assert after.spot_sigma_px > 1.5 * before.spot_sigma_px  # and it defocuses


@pytest.mark.parametrize(
    ("role", "delta_mm", "rel"),
    [("relay", 5.0, 0.15), ("relay", -5.0, 0.15), ("screen", -5.0, 1.0), ("relay", 10.0, 0.4)],
)
def test_a_stage_set_5_mm_off_still_measures_with_the_right_sign(bench, role, delta_mm, rel):
    _, after, predicted, measured = offset_measurement(*bench, role, delta_mm)
    # 5 mm is ~5 % of scale: the outer dots move by a quarter of a spacing, and they blur (the
    # screen's defocused dots break up, so only the sign is graded there); 10 mm moves them by
    # about half a spacing, past where nearest-neighbour matching pairs the wrong dots (and the
    # blurred outer dots of the traced lenses are lost: 18 of 63 matched, the value 33 % low)
    assert abs(predicted) > 3.0
    assert after.matched_dots >= 15
    assert np.sign(measured) == np.sign(predicted)
    assert measured == pytest.approx(predicted, rel=rel)


def test_jittered_grid_keeps_the_layout_and_breaks_its_period():
    grid = alignment_dots_px(1920, 1200)
    assert grid.shape == (63, 2)
    assert np.all(grid == np.rint(grid))
    assert np.all((grid >= 0) & (grid <= [1919, 1199]))
    assert np.array_equal(grid, alignment_dots_px(1920, 1200))  # seeded: the same every time
    regular = dot_grid_px(1920, 1200)
    offset = np.abs(grid - regular)
    assert offset.max() <= 0.15 * 160 + 0.5 and offset.std() > 5.0


def test_moving_the_camera_along_a_collimated_beam_keeps_the_scale():
    positions = {"screen": 100.0, "relay": 234.64, "collimator": 536.48, "camera": 641.18}
    moved = {**positions, "camera": 661.18}
    f_c, f_r = 86.8, 82.8
    # a nominal bench is collimated: the chief-ray slope does not depend on the pupil position
    assert chief_ray_slope(moved, f_c, f_r) == pytest.approx(
        chief_ray_slope(positions, f_c, f_r), rel=1e-3
    )
    assert stage_differences_mm(moved, positions)["camera"] == pytest.approx(20.0)


def test_tolerances_and_focus_metric():
    sigma = spot_sigma_px([2 * np.pi * 4.0 * 100.0], [100.0])
    assert sigma[0] == pytest.approx(2.0)  # flux of a Gaussian with sigma 2 px and peak 100
    good = AlignmentMeasurement((1.0, 1.0), 0.05, 0.2, 1.0, 60, 63, 0.5)
    assert all(good.within(AlignmentTolerances()).values())
    bad = AlignmentMeasurement((10.0, 0.0), -0.3, -0.8, 3.5, 60, 63, 0.5)
    assert not any(bad.within(AlignmentTolerances()).values())


def test_a_dark_frame_says_what_to_check(bench):
    bench, grid = bench
    with pytest.raises(RetinaError, match="spots found"):
        measure_alignment(
            np.zeros((100, 100), np.uint16),
            grid,
            screen_camera_for_bench(bench),
            bench.camera.intrinsics,
        )
