"""The HIL preview's compensated star frames, heat maps and limb measurement, on synthetic truth."""

import cv2
import numpy as np
import pytest

from hardware.base import CameraIntrinsics, RadiometricCurve
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera, project_distorted, screen_camera
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.limb import fit_limb, intended_scene, limb_errors
from retina_gui.core.hil.scenes import Ellipse, StarField, moon_scene
from retina_gui.core.hil.stars import error_heat_map, star_display_image, visible_stars
from retina_gui.core.imaging.radiometry import display_frame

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


@pytest.mark.parametrize("mode", ["subpixel", "pixelic"])
def test_defocused_stars_are_spots_at_their_compensated_positions(calibration, mode):
    field = StarField(np.array([[600.3, 400.7], [1300.8, 900.2]]), np.zeros(2), np.array([1, 0.3]))
    image = star_display_image(calibration, field, mode, psf_sigma_px=1.5)
    shown = upstream_screen_px(calibration, field.xy_px)
    if mode == "pixelic":
        shown = np.rint(shown)
    for (x, y), flux in zip(shown, field.flux, strict=True):
        position, total = centroid(image, int(round(x)), int(round(y)), r=8)
        assert position == pytest.approx([x, y], abs=1e-4) and total == pytest.approx(flux)
        assert image[int(round(y)), int(round(x))] < 0.1 * flux  # spread over ~40 pixels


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


@pytest.mark.parametrize("shift_px", [(0.0, 0.0), (0.6, -0.3)])
def test_limb_of_an_ideal_frame_measures_its_shift(calibration, shift_px):
    """A camera frame of the intended scene itself, blurred by a 1.5 px spot and moved by
    shift_px: the camera has no distortion here, so the limb is K_f K_s^-1 of the truth ellipse
    (scaled by f_f / |f_s|), and the measured limb is that ellipse moved by shift_px."""
    moon = moon_scene(SCREEN, (900.0, 650.0), 0.6, 30.0, 20.0, shading="lommel-seeliger")
    centre = project_distorted(SCREEN.los(moon.limb.centre_px), CAMERA)[0]
    radii = moon.limb.radii_px * CAMERA.camera_matrix[0, 0] / abs(SCREEN.focal_px)
    pixels = np.stack(np.mgrid[0:1536, 0:2048][::-1], axis=-1).astype(float)
    seen = intended_scene(calibration, moon.image)(pixels - shift_px)
    frame = 100 + 4000 * cv2.GaussianBlur(seen, (0, 0), 1.5)
    errors = limb_errors(calibration, moon, frame)
    stats = errors.statistics
    assert stats["limb_points"] >= 150 and stats["edge_blur_sigma_px"] == pytest.approx(
        1.5, abs=0.3
    )
    assert errors.truth.centre_px == pytest.approx(centre, abs=1e-3)
    assert errors.truth.radii_px == pytest.approx(np.sort(radii)[::-1], abs=1e-3)
    # on half a limb the shift along the Sun trades off against the radius: to 0.1 px
    assert stats["centre_shift_px"] == pytest.approx(shift_px, abs=0.1)
    assert abs(stats["radius_change_px"]) < 0.1
    if shift_px == (0.0, 0.0):
        assert abs(stats["mean_offset_px"]) < 0.03 and stats["abs_offset_px"]["max"] < 0.2
    with pytest.raises(RetinaError, match="limb edge points"):
        limb_errors(calibration, moon, np.full((1536, 2048), 100.0))  # no Moon in the frame


# the camera itself as the screen camera: scenes rendered straight into camera pixels
CAMERA_AS_SCREEN = ScreenCamera(2048, 1536, 7246.4)


@pytest.mark.parametrize("sun_deg", [30.0, -135.0])
@pytest.mark.parametrize("phase_deg", [0.0, 20.0, 30.0, 60.0, 90.0])
def test_lit_limb_fit_is_unbiased_at_every_phase(phase_deg, sun_deg):
    """Scan lines from the Sun find only the lit limb; its points lie on the truth ellipse
    (bias < 0.1 px, none beyond 0.5 px) from a prediction 3 px and 2 % off (section 6.2)."""
    moon = moon_scene(
        CAMERA_AS_SCREEN, (1100.3, 700.7), 0.8, phase_deg, sun_deg, "lommel-seeliger", 0.5, 8
    )
    frame = np.random.default_rng(1).poisson(80 + 3000 * moon.image).astype(np.uint16)
    truth = moon.limb
    predicted = Ellipse(truth.centre_px + [2.5, -1.5], 1.02 * truth.radii_px, truth.angle_deg)
    fit = fit_limb(frame, predicted, sun_deg)
    offset = truth.radial_offset(fit.points_px)
    assert len(offset) >= 170 and fit.inliers.sum() >= 170
    assert abs(offset[fit.inliers].mean()) < 0.1
    assert np.abs(offset).max() < 0.5  # every edge point found, not only the inliers
    sunward = fit.points_px - truth.centre_px
    sun = np.array([np.cos(np.radians(sun_deg)), np.sin(np.radians(sun_deg))])
    assert np.all(sunward @ sun > 0.3 * truth.radii_px[1])  # the limb towards the Sun only
    # the fitted ellipse runs on the truth along the lit limb it was fitted to (on half a limb
    # its centre and radii trade off: they are only good to about half a pixel each)
    arc = fit.ellipse.points(720)
    arc = arc[(arc - truth.centre_px) @ sun > 0.5 * truth.radii_px[1]]
    assert np.abs(truth.radial_offset(arc)).max() < 0.25
    assert fit.ellipse.centre_px == pytest.approx(truth.centre_px, abs=1.0)


def test_only_stars_the_camera_sees_are_kept(calibration):
    # 0.15 rad is on the display (x ~ 226 px) but beyond the camera frame (x ~ 2110 px)
    inside, beyond = SCREEN.pixels(np.array([[0.01, 0.01], [0.15, 0.0]]))
    assert 0 < beyond[0] < SCREEN.width
    field = StarField(np.array([inside, beyond]), np.array([2.0, 3.0]), np.array([1.0, 0.4]))
    kept = visible_stars(calibration, field)
    assert kept.xy_px.tolist() == [inside.tolist()] and kept.flux.tolist() == [1.0]


def test_blur_correction_takes_the_bright_rim_out():
    """Blurred, a gibbous Moon's bright rim moves the gradient maximum outwards; with the scene's
    own image blurred to the frame's edge length the edges are back on the limb."""
    moon = moon_scene(CAMERA_AS_SCREEN, (1100.3, 700.7), 0.8, 60.0, 30.0, "lommel-seeliger", 0.5, 8)
    blurred = cv2.GaussianBlur(moon.image, (0, 0), 1.6)
    frame = np.random.default_rng(2).poisson(80 + 3000 * blurred).astype(np.uint16)

    def scene(xy_px):
        col, row = np.rint(xy_px).astype(np.int64).transpose(-1, *range(xy_px.ndim - 1))
        return moon.image[np.clip(row, 0, 1535), np.clip(col, 0, 2047)]

    raw = fit_limb(frame, moon.limb, 30.0)
    corrected = fit_limb(frame, moon.limb, 30.0, scene)
    assert raw.blur_sigma_px is None and corrected.blur_sigma_px == pytest.approx(1.6, abs=0.3)
    assert moon.limb.radial_offset(raw.points_px).mean() > 0.1
    assert abs(moon.limb.radial_offset(corrected.points_px).mean()) < 0.05
