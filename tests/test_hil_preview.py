"""The HIL preview's compensated star frames, heat maps and limb measurement, on synthetic truth."""

import numpy as np
import pytest

from hardware.base import CameraIntrinsics, RadiometricCurve
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import project_distorted, screen_camera
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil_preview import (
    display_frame,
    error_heat_map,
    limb_errors,
    lit_limb_points,
    star_display_image,
    visible_stars,
)
from retina_gui.core.scenes import StarField, moon_scene

SCREEN = screen_camera(1920, 1200, 0.0096, 86.8, 14.0, inverted=True)
CAMERA = CameraIntrinsics(
    np.array([[7246.4, 0, 1023.5], [0, 7246.4, 767.5], [0, 0, 1.0]]), np.zeros(5), 2048, 1536
)


@pytest.fixture(scope="module")
def calibration():
    """A facility that rotates LoSes by 0.2 deg and scales them by 0.3 %, fitted exactly."""
    grid = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 25), np.linspace(-0.07, 0.07, 19)), -1)
    los = grid.reshape(-1, 2)
    c, s = np.cos(np.radians(0.2)), np.sin(np.radians(0.2))
    seen = 1.003 * los @ np.array([[c, s], [-s, c]])
    model, _ = fit_error_model(los, seen, 2)
    return Calibration(SCREEN, CAMERA, model)


def centroid(image, x, y, r=3):
    rows, cols = np.mgrid[y - r : y + r + 1, x - r : x + r + 1]
    patch = image[y - r : y + r + 1, x - r : x + r + 1]
    return np.array([(patch * cols).sum(), (patch * rows).sum()]) / patch.sum(), patch.sum()


def test_subpixel_stars_sit_at_their_compensated_positions(calibration):
    field = StarField(np.array([[600.3, 400.7], [1300.8, 900.2]]), np.zeros(2), np.array([1, 0.3]))
    image = star_display_image(calibration, field, "subpixel")
    shown = upstream_screen_px(calibration, field.xy_px)
    assert not np.allclose(shown, field.xy_px, atol=1.0)  # the compensation moved them
    for (x, y), flux in zip(shown, field.flux, strict=True):
        position, total = centroid(image, int(round(x)), int(round(y)))
        assert position == pytest.approx([x, y], abs=1e-9) and total == pytest.approx(flux)


def test_pixelic_stars_light_one_pixel_each(calibration):
    field = StarField(np.array([[600.3, 400.7], [1300.8, 900.2]]), np.zeros(2), np.array([1, 0.3]))
    image = star_display_image(calibration, field, "pixelic")
    lit = np.argwhere(image > 0)[:, ::-1]
    expected = np.rint(upstream_screen_px(calibration, field.xy_px)).astype(int)
    assert sorted(map(tuple, lit)) == sorted(map(tuple, expected))
    with pytest.raises(RetinaError, match="no calibration"):
        star_display_image(None, field, "pixelic")
    with pytest.raises(RetinaError, match="mode"):
        star_display_image(calibration, field, "dense")


def test_display_frame_maps_intensity_through_the_curve():
    curve = RadiometricCurve(2.2, 8)
    frame = display_frame(np.array([[0.0, 0.5, 1.0, 1.7]]), curve)
    assert frame.tolist() == [[0, round(255 * 0.5 ** (1 / 2.2)), 255, 255]]


def test_heat_map_averages_values_per_cell():
    xy = np.array([[10.0, 10.0], [100.0, 20.0], [300.0, 10.0], [10.0, 200.0]])
    heat = error_heat_map(xy, np.array([1.0, 3.0, 5.0, 7.0]), 400, 256, cell_px=128)
    assert heat.shape == (2, 4)
    assert heat[0, 0] == 2.0 and heat[0, 2] == 5.0 and heat[1, 0] == 7.0
    assert np.isnan(heat[1, 3])


def test_limb_of_an_ideal_frame_has_no_offset(calibration):
    """A camera frame of the intended limb itself (the camera has no distortion here, so the
    limb is K_f K_s^-1 of the truth ellipse: an ellipse scaled by f_f / |f_s|) measures none."""
    moon = moon_scene(SCREEN, (900.0, 650.0), 0.6, 0.0, shading="lommel-seeliger")
    centre = project_distorted(SCREEN.los(moon.limb.centre_px), CAMERA)[0]
    radii = moon.limb.radii_px * CAMERA.camera_matrix[0, 0] / abs(SCREEN.focal_px)
    rows, cols = np.mgrid[0:1536, 0:2048].astype(float)
    t = np.radians(moon.limb.angle_deg)
    u = (cols - centre[0]) * np.cos(t) + (rows - centre[1]) * np.sin(t)
    v = -(cols - centre[0]) * np.sin(t) + (rows - centre[1]) * np.cos(t)
    inside_px = (1 - np.sqrt((u / radii[0]) ** 2 + (v / radii[1]) ** 2)) * radii.mean()
    frame = 100 + 2000 * np.clip(inside_px + 0.5, 0, 1)  # a flat disc, anti-aliased
    errors = limb_errors(calibration, moon, frame)
    assert errors.statistics["limb_points"] >= 150
    assert abs(errors.statistics["median_offset_px"]) < 0.05
    assert errors.statistics["abs_offset_px"]["max"] < 0.1
    crescent = moon_scene(SCREEN, (900.0, 650.0), 0.6, 120.0, sun_position_angle_deg=0.0)
    lit = lit_limb_points(crescent) - crescent.limb.centre_px
    assert np.all(lit[:, 0] > 0.3 * crescent.limb.radii_px[1])  # only the limb towards the Sun


def test_only_stars_the_camera_sees_are_kept(calibration):
    # 0.15 rad is on the display (x ~ 226 px) but beyond the camera frame (x ~ 2110 px)
    inside, beyond = SCREEN.pixels(np.array([[0.01, 0.01], [0.15, 0.0]]))
    assert 0 < beyond[0] < SCREEN.width
    field = StarField(np.array([inside, beyond]), np.array([2.0, 3.0]), np.array([1.0, 0.4]))
    kept = visible_stars(calibration, field)
    assert kept.xy_px.tolist() == [inside.tolist()] and kept.flux.tolist() == [1.0]
