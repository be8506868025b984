"""Star fields and Moon scenes: fluxes, positions, limb ellipses and shading vs closed forms."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.calibration.projection import screen_camera
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.scenes import (
    limb_ellipse,
    magnitude_to_flux,
    moon_scene,
    render_star_field,
    star_field,
)

# the simulated bench's K_s (two-lens facility, inverted) and a collimator-only one (upright)
INVERTED = screen_camera(1920, 1200, 0.0096, 86.8, 14.0, inverted=True)
UPRIGHT = screen_camera(1920, 1200, 0.0096, 86.8, None, inverted=False)
REGION = ScreenRegion(100.0, 80.0, 1800.0, 1100.0)


def image_centroid(image):
    rows, cols = np.indices(image.shape)
    total = image.sum()
    return np.array([(image * cols).sum() / total, (image * rows).sum() / total])


def test_pogson_five_magnitudes_are_a_factor_100():
    flux = magnitude_to_flux([2.0, 7.0, 4.5], reference_magnitude=2.0)
    assert flux == pytest.approx([1.0, 0.01, 10**-1.0])


def test_star_field_is_seeded_separated_inside_the_region():
    field = star_field(REGION, 300, magnitude_range=(2.0, 6.0), min_separation_px=15.0, seed=4)
    again = star_field(REGION, 300, magnitude_range=(2.0, 6.0), min_separation_px=15.0, seed=4)
    other = star_field(REGION, 300, magnitude_range=(2.0, 6.0), min_separation_px=15.0, seed=5)
    assert len(field) == 300 and np.array_equal(field.xy_px, again.xy_px)
    assert not np.allclose(field.xy_px[:10], other.xy_px[:10])
    assert REGION.contains(field.xy_px).all()
    nearest = cKDTree(field.xy_px).query(field.xy_px, 2)[0][:, 1]
    assert nearest.min() >= 15.0
    assert field.magnitude.min() >= 2.0 and field.magnitude.max() <= 6.0
    assert field.flux == pytest.approx(10 ** (-0.4 * (field.magnitude - 2.0)))
    x, y, f = field.stars()[7]
    assert (x, y, f) == pytest.approx((*field.xy_px[7], field.flux[7]))


def test_star_counts_follow_the_requested_slope():
    field = star_field(REGION, 400, magnitude_range=(2.0, 7.0), count_slope=0.5, seed=2)
    # dN/dm ~ 10^(0.5 m): the faintest magnitude of the five holds 10^2.5 / sum of the others...
    faint_share = np.mean(field.magnitude > 6.0)
    expected = (10**3.5 - 10**3.0) / (10**3.5 - 10**1.0)
    assert faint_share == pytest.approx(expected, abs=0.06)


def test_rendered_stars_keep_flux_and_centroid():
    field = star_field(REGION, 50, magnitude_range=(2.0, 4.0), min_separation_px=30.0, seed=1)
    image = render_star_field(field, 1920, 1200)
    assert image.sum() == pytest.approx(field.flux.sum())
    for (x, y), flux in zip(field.xy_px[:5], field.flux[:5], strict=True):
        c, r = int(round(x)), int(round(y))
        patch = np.zeros_like(image)
        patch[r - 2 : r + 3, c - 2 : c + 3] = image[r - 2 : r + 3, c - 2 : c + 3]
        assert patch.sum() == pytest.approx(flux)
        assert image_centroid(patch) == pytest.approx([x, y], abs=1e-9)


@pytest.mark.parametrize("sigma_px", [0.6, 2.5])
def test_defocused_stars_keep_flux_centroid_and_spread(sigma_px):
    field = star_field(REGION, 40, magnitude_range=(2.0, 4.0), min_separation_px=40.0, seed=3)
    image = render_star_field(field, 1920, 1200, psf_sigma_px=sigma_px)
    assert image.sum() == pytest.approx(field.flux.sum(), rel=1e-12)
    reach = int(np.ceil(5 * sigma_px)) + 1
    rows, cols = np.indices(image.shape)
    for (x, y), flux in zip(field.xy_px[:8], field.flux[:8], strict=True):
        c, r = int(round(x)), int(round(y))
        patch = np.zeros_like(image)
        patch[r - reach : r + reach + 1, c - reach : c + reach + 1] = image[
            r - reach : r + reach + 1, c - reach : c + reach + 1
        ]
        assert patch.sum() == pytest.approx(flux, rel=1e-12)
        centre = image_centroid(patch)
        # pixels sample the spot: its centroid aliases by at most exp(-2 pi^2 sigma^2) / pi
        assert centre == pytest.approx(
            [x, y], abs=np.exp(-2 * np.pi**2 * sigma_px**2) / np.pi + 1e-5
        )
        # a Gaussian integrated over pixels: variance sigma^2 plus the pixel's 1/12 (aliased too)
        variance = (patch * (cols - centre[0]) ** 2).sum() / patch.sum()
        assert variance == pytest.approx(sigma_px**2 + 1 / 12, rel=5e-3)
    peak = render_star_field(field, 1920, 1200).max()
    assert image.max() < peak  # spread, not a point source
    with pytest.raises(RetinaError, match="PSF sigma"):
        render_star_field(field, 1920, 1200, psf_sigma_px=-1.0)


def test_bad_star_fields_are_refused():
    with pytest.raises(RetinaError, match="bright <= faint"):
        star_field(REGION, 10, magnitude_range=(6.0, 2.0))
    with pytest.raises(RetinaError, match="do not fit"):
        star_field(ScreenRegion(0, 0, 100, 100), 500, min_separation_px=20.0)


def test_on_axis_limb_is_a_circle_of_f_tan_theta():
    limb = limb_ellipse(INVERTED, [0.0, 0.0, 1.0], np.radians(0.5))
    radius = abs(INVERTED.focal_px) * np.tan(np.radians(0.5))
    assert limb.radii_px == pytest.approx([radius, radius], rel=1e-9)
    assert limb.centre_px == pytest.approx(INVERTED.centre_px, abs=1e-9)


@pytest.mark.parametrize("screen", [INVERTED, UPRIGHT], ids=["inverted", "upright"])
def test_off_axis_limb_ellipse_holds_the_tangent_cone(screen):
    scene = moon_scene(screen, (1500.0, 1000.0), 0.6, 30.0)
    limb = scene.limb
    # rays at exactly theta from the sphere's direction, projected through K_s
    c = np.append(screen.los([1500.0, 1000.0])[0], 1.0)
    c /= np.linalg.norm(c)
    u = np.cross(c, [0, 0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(c, u)
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    theta = np.radians(0.6)
    rays = np.cos(theta) * c + np.sin(theta) * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v))
    limb_px = screen.pixels(rays[:, :2] / rays[:, 2:])
    offset = limb_px - limb.centre_px
    direction = np.arctan2(offset[:, 1], offset[:, 0])
    assert np.linalg.norm(offset, axis=1) == pytest.approx(limb.radius_towards(direction), abs=1e-6)
    assert limb.radii_px[0] > limb.radii_px[1]  # stretched radially off-axis
    radial = np.degrees(np.arctan2(*(limb.centre_px - screen.centre_px)[::-1]))
    assert (limb.angle_deg - radial + 90) % 180 - 90 == pytest.approx(0.0, abs=0.5)


def test_full_moon_fluxes_match_the_disc_integrals():
    lambert = moon_scene(INVERTED, (959.5, 599.5), 0.5, 0.0, shading="lambert", brightness=0.5)
    seeliger = moon_scene(INVERTED, (959.5, 599.5), 0.5, 0.0, shading="lommel-seeliger")
    r = lambert.limb.radii_px[0]
    # orthographic integrals; perspective brightens the limb by O(theta) = 0.9 %
    assert lambert.image.sum() == pytest.approx(0.5 * 2 * np.pi / 3 * r**2, rel=1e-2)
    assert seeliger.image.sum() == pytest.approx(0.5 * np.pi * r**2, rel=1e-2)
    assert seeliger.image[590:610, 950:970] == pytest.approx(0.5, abs=1e-3)  # flat at full phase
    assert image_centroid(lambert.image) == pytest.approx(lambert.limb.centre_px, abs=1e-3)


@pytest.mark.parametrize("screen", [INVERTED, UPRIGHT], ids=["inverted", "upright"])
def test_half_moon_centroid_is_3pi_over_16_radii_towards_the_sun(screen):
    scene = moon_scene(screen, (959.5, 599.5), 0.5, 90.0, sun_position_angle_deg=90.0)
    r = scene.limb.radii_px[0]
    shift = image_centroid(scene.image) - scene.limb.centre_px
    # Lambert, I ~ x on the lit half: x_bar = (pi r^4 / 8) / (2 r^3 / 3) = 3 pi r / 16
    assert shift == pytest.approx([0.0, 3 * np.pi / 16 * r], abs=0.01 * r)


def test_centroid_moves_towards_the_sun_as_the_phase_grows():
    shifts = []
    for phase in (0.0, 45.0, 90.0, 135.0):
        scene = moon_scene(INVERTED, (959.5, 599.5), 0.5, phase, sun_position_angle_deg=180.0)
        shifts.append(image_centroid(scene.image)[0] - scene.limb.centre_px[0])
    assert shifts[0] == pytest.approx(0.0, abs=1e-3)
    assert np.all(np.diff(shifts) < 0)  # the bright limb is towards -x


def test_bad_moon_parameters_are_refused():
    with pytest.raises(RetinaError, match="shading"):
        moon_scene(INVERTED, (900, 600), 0.5, shading="phong")
    with pytest.raises(RetinaError, match="phase"):
        moon_scene(INVERTED, (900, 600), 0.5, 200.0)
    with pytest.raises(RetinaError, match="off the screen"):
        moon_scene(INVERTED, (-500, -500), 0.5)
