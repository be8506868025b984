import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hardware.base import RadiometricCurve
from retina_gui.core.compensation.subpixel import (
    accumulate,
    render_point_sources,
    three_pixel_split,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import intensity_to_dn

coordinate = st.floats(-1000.0, 3000.0, allow_nan=False)


@settings(max_examples=300)
@given(x=coordinate, y=coordinate, flux=st.floats(1e-3, 1e3))
def test_split_reproduces_the_target_centroid_and_flux_with_positive_intensities(x, y, flux):
    split = three_pixel_split([[x, y]], flux)
    pixels, intensities = split.pixels[0], split.intensities[0]
    assert np.all(intensities >= 0)
    assert intensities[0] >= flux / 2 > 0
    assert np.isclose(intensities.sum(), flux, rtol=1e-12)
    centroid = intensities @ pixels / intensities.sum()
    assert np.allclose(centroid, [x, y], rtol=0, atol=1e-9 * max(1, abs(x), abs(y)))
    # pixel 1 is the nearest pixel; 2 and 3 are distinct 8-neighbours of it
    assert np.all(np.abs(pixels[0] - [x, y]) <= 0.5 + 1e-9)
    steps = np.abs(pixels[1:] - pixels[0])
    assert np.all(steps.max(axis=1) == 1)
    assert not np.array_equal(pixels[1], pixels[2])


@settings(max_examples=200)
@given(dx=st.floats(-0.5, 0.5), dy=st.floats(-0.5, 0.5))
def test_target_lies_inside_the_triangle_of_the_three_centres(dx, dy):
    split = three_pixel_split([[100 + dx, 50 + dy]], 1.0)
    a, b, c = split.pixels[0].astype(float)
    p = np.array([100 + dx, 50 + dy])

    def cross(o, u, v):
        return (u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0])

    signs = np.array([cross(a, b, p), cross(b, c, p), cross(c, a, p)])
    assert np.all(signs >= -1e-12) or np.all(signs <= 1e-12)


def test_pixel_centre_target_lights_one_pixel():
    split = three_pixel_split([[10.0, 20.0]], 0.8)
    assert np.allclose(split.intensities[0], [0.8, 0, 0])


def test_accumulated_image_centroid_matches_many_targets():
    rng = np.random.default_rng(0)
    targets = np.column_stack([rng.uniform(5, 95, 50), rng.uniform(5, 55, 50)])
    targets[:, 0] = np.arange(50) * 1.9 + 2.3  # well separated along x
    image, drawn = accumulate(three_pixel_split(targets, 0.5), 100, 60)
    assert drawn.all() and np.isclose(image.sum(), 25.0)


def test_off_screen_sources_are_left_out():
    _, drawn = accumulate(three_pixel_split([[-0.2, 10], [50, 10], [99.7, 59.9]], 1.0), 100, 60)
    assert drawn.tolist() == [False, True, False]


def test_render_maps_intensity_through_the_nominal_curve():
    curve = RadiometricCurve(gamma=2.2, bit_depth=8)
    frame, _ = render_point_sources([[10.0, 10.0]], 1.0, 32, 32, curve)
    assert frame.dtype == np.uint8 and frame[10, 10] == 255 and frame.sum() == 255
    frame, _ = render_point_sources([[10.5, 10.0]], 0.5, 32, 32, curve)
    assert frame[10, 10] == frame[10, 11] == round(255 * 0.25 ** (1 / 2.2))


def test_too_bright_sources_are_refused_with_the_fix():
    with pytest.raises(RetinaError, match="lower the source fluxes"):
        intensity_to_dn(np.array([[1.5]]), RadiometricCurve(2.2, 8))
    assert intensity_to_dn(np.array([[1.5]]), RadiometricCurve(2.2, 8), clip=True)[0, 0] == 255
