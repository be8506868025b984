import numpy as np
import pytest
from scipy.spatial import cKDTree

from retina_gui.core.calibration.patterns import (
    ScreenRegion,
    calibration_patterns,
    pattern_frame,
    pixel_keys,
    predicted_camera_px,
    validation_targets,
    visible_region,
)
from retina_gui.core.calibration.projection import screen_camera
from retina_gui.core.errors import RetinaError

from .synthetic import camera_25mm

CAMERA = camera_25mm()
FOV_DEG = float(np.degrees(2 * np.arctan(1536 * 3.45e-3 / 2 / 25)))
SCREEN = screen_camera(1920, 1200, 9.6e-3, 86.8, FOV_DEG, inverted=True)


def test_screen_camera_has_the_camera_fov_on_the_short_side():
    # f_s = f_c / (|M| pitch) makes the screen's 1200 rows span the camera's FoV
    half_height_los = 599.5 / abs(SCREEN.focal_px)
    assert np.isclose(2 * np.degrees(np.arctan(half_height_los)), FOV_DEG, rtol=2e-3)
    assert SCREEN.focal_px < 0  # the relay inverts the screen
    assert 30 < SCREEN.ifov_arcsec < 40


def test_visible_region_is_the_central_screen_band_the_camera_sees():
    region = visible_region(SCREEN, CAMERA)
    width = region.x1 - region.x0
    assert np.isclose(width, 1200 * 2048 / 1536, rtol=0.03)  # camera aspect on the screen
    assert region.y0 == 0 and region.y1 == 1199
    assert np.isclose((region.x0 + region.x1) / 2, 959.5, atol=2)


def test_calibration_patterns_are_sparse_disjoint_and_cover_the_region():
    region = visible_region(SCREEN, CAMERA, margin_px=4)
    patterns = calibration_patterns(region, step_px=18, split=2, copies=2)
    assert len(patterns) == 8
    every = np.vstack([p.dots_px for p in patterns])
    assert len(np.unique(pixel_keys(every))) == len(every)
    assert np.array_equal(every, np.rint(every)) and region.contains(every).all()
    ids = np.concatenate([p.ids for p in patterns])
    assert np.array_equal(np.sort(ids), np.arange(len(every)))
    for pattern in patterns:
        nearest = cKDTree(pattern.dots_px).query(pattern.dots_px, k=2)[0][:, 1]
        assert nearest.min() >= 0.6 * 36 - 1.5
    # the whole set is dense: every region point has a dot within about a step
    fraction = np.linspace(0.02, 0.98, 50)
    probe = np.column_stack(
        [
            region.x0 + fraction * (region.x1 - region.x0),
            region.y0 + fraction * (region.y1 - region.y0),
        ]
    )
    assert cKDTree(every).query(probe)[0].max() < 18


def test_validation_targets_never_reuse_a_calibration_pixel():
    region = visible_region(SCREEN, CAMERA, margin_px=4)
    calibration = np.vstack([p.dots_px for p in calibration_patterns(region)])
    patterns = validation_targets(region, 3000, spacing_px=36, exclude_px=calibration)
    targets = np.vstack([p.dots_px for p in patterns])
    assert len(targets) == 3000
    assert not np.isin(pixel_keys(targets), pixel_keys(calibration)).any()
    assert not np.allclose(targets, np.rint(targets))
    for pattern in patterns:
        assert (
            cKDTree(pattern.dots_px).query(pattern.dots_px, k=2)[0][:, 1].min() >= 0.6 * 36 - 1e-9
        )


def test_pattern_frame_lights_exactly_the_dots():
    frame = pattern_frame([[3, 4], [10.2, 7.8]], 20, 10, level_dn=200)
    assert frame.dtype == np.uint8 and frame.sum() == 400 and frame[4, 3] == frame[8, 10] == 200
    with pytest.raises(RetinaError, match="outside"):
        pattern_frame([[30, 4]], 20, 10, level_dn=200)


def test_nominal_prediction_inverts_the_screen():
    top_left, bottom_right = predicted_camera_px([[0, 0], [1919, 1199]], SCREEN, CAMERA)
    assert top_left[0] > 1800 and top_left[1] > 1500
    assert bottom_right[0] < 250 and bottom_right[1] < 40


def test_bad_pattern_parameters_are_refused():
    with pytest.raises(RetinaError, match="jitter"):
        calibration_patterns(ScreenRegion(0, 0, 100, 100), jitter_fraction=0.6)
