"""Upstream pixelic remap and downstream correction against a synthetic facility."""

import numpy as np
import pytest

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera, camera_los, project_distorted
from retina_gui.core.compensation.downstream import (
    DownstreamCompensator,
    downstream_centroids,
    downstream_los,
    smooth_pixel_map,
)
from retina_gui.core.compensation.pixelic import (
    PixelicCompensator,
    pixelic_points,
    upstream_screen_px,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.centroids import detect_spots

from .synthetic import SyntheticFacility, camera_25mm, render_spots

SCREEN = ScreenCamera(640, 400, -1900.0)
FACILITY = SyntheticFacility(rotation_deg=0.5, scale=1.02, shift=(1e-3, -5e-4), k1=0.3)


@pytest.fixture(scope="module")
def calibration():
    axis_x, axis_y = np.linspace(-20, 660, 60), np.linspace(-20, 420, 40)
    x, y = np.meshgrid(axis_x, axis_y)
    los_s = SCREEN.los(np.column_stack([x.ravel(), y.ravel()]))
    model, _ = fit_error_model(los_s, FACILITY.forward(los_s), degree=6)
    return Calibration(SCREEN, camera_25mm(), model)


def test_upstream_points_land_where_the_facility_shows_the_intended_los(calibration):
    targets = np.array([[100.3, 50.7], [320.0, 200.0], [600.9, 380.2]])
    shown = upstream_screen_px(calibration, targets)
    seen = FACILITY.forward(SCREEN.los(shown))
    assert np.max(np.abs(seen - SCREEN.los(targets))) * abs(SCREEN.focal_px) < 1e-3  # screen px
    assert not np.allclose(shown, targets, atol=1)  # the facility error is several pixels
    assert np.array_equal(pixelic_points(calibration, targets), np.rint(shown))


def test_remapped_image_puts_each_feature_at_its_compensated_position(calibration):
    rng = np.random.default_rng(2)
    x, y = np.meshgrid(np.arange(60, 600, 60.0), np.arange(60, 360, 60.0))
    targets = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (x.size, 2))
    intended = render_spots(targets, 4000.0, (400, 640), sigma_px=1.5, background=0, read_noise=0)
    compensated = PixelicCompensator(calibration).apply(intended.astype(np.float32))
    found = detect_spots(compensated, k_sigma=3).xy_px
    expected = upstream_screen_px(calibration, targets)
    nearest = np.linalg.norm(found[None] - expected[:, None], axis=2).argmin(axis=1)
    assert np.max(np.linalg.norm(found[nearest] - expected, axis=1)) < 0.05


def test_remap_keeps_the_dtype_and_refuses_other_sizes(calibration):
    compensator = PixelicCompensator(calibration)
    image = np.full((400, 640), 200, np.uint8)
    out = compensator.apply(image)
    assert out.dtype == np.uint8 and out.shape == (400, 640) and out[200, 320] == 200
    with pytest.raises(RetinaError, match="display's resolution"):
        compensator.apply(np.zeros((10, 10), np.uint8))


def test_downstream_centroids_undo_the_facility(calibration):
    camera = calibration.camera
    intended = SCREEN.los(np.array([[50.0, 60.0], [320.0, 200.0], [590.0, 330.0]]))
    observed = project_distorted(FACILITY.forward(intended), camera)
    assert np.allclose(downstream_los(calibration, observed), intended, atol=1e-7)
    assert np.allclose(
        downstream_centroids(calibration, observed), project_distorted(intended, camera), atol=1e-3
    )


def test_downstream_frame_moves_a_spot_to_its_in_orbit_position():
    # a small camera keeps the whole-frame maps cheap
    screen = ScreenCamera(320, 240, 1000.0)
    big = camera_25mm()
    matrix = big.camera_matrix.copy()
    matrix[:2] /= 8
    matrix[0, 2], matrix[1, 2] = 127.5, 95.5
    camera = type(big)(matrix, big.dist_coeffs, 256, 192)
    los_s = camera_los(
        np.column_stack(
            [c.ravel() for c in np.meshgrid(np.arange(-10, 266, 8.0), np.arange(-10, 202, 8.0))]
        ),
        camera,
    )
    model, _ = fit_error_model(los_s, FACILITY.forward(los_s), degree=6)
    calibration = Calibration(screen, camera, model)
    intended = camera_los(np.array([[140.2, 80.6]]), camera)
    observed = project_distorted(FACILITY.forward(intended), camera)
    frame = render_spots(observed, 5000.0, (192, 256), sigma_px=1.2, background=0, read_noise=0)
    corrected = DownstreamCompensator(calibration).apply(frame.astype(np.float32))
    found = detect_spots(corrected, k_sigma=3).xy_px
    assert len(found) == 1
    assert np.linalg.norm(found[0] - [140.2, 80.6]) < 0.05


def test_smooth_pixel_map_matches_the_exact_warp_to_float_precision():
    def warp(xy):
        centre = np.array([320.0, 240.0])
        d = xy - centre
        return centre + d * (1 + 2e-7 * np.sum(d**2, axis=1, keepdims=True)) + [3.2, -1.7]

    map_x, map_y = smooth_pixel_map(warp, 640, 480)
    ys, xs = np.mgrid[0:480:7, 0:640:5]
    exact = warp(np.column_stack([xs.ravel(), ys.ravel()]).astype(float))
    approx = np.column_stack([map_x[ys, xs].ravel(), map_y[ys, xs].ravel()])
    assert map_x.shape == (480, 640) and map_x.dtype == np.float32
    assert np.max(np.abs(approx - exact)) < 1e-3
