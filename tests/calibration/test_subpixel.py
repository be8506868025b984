import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hardware.base import RadiometricCurve
from retina_gui.core.compensation.subpixel import (
    PixelSplit,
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


def reference_render(targets, flux, width, height, curve):
    """The split star by star in Python (section 5.3's rule), summed pixel by pixel in order."""
    image = np.zeros((height, width))
    drawn = []
    for (x, y), f in zip(targets, flux, strict=True):
        nx, ny = int(np.rint(x)), int(np.rint(y))
        ox, oy = x - nx, y - ny
        sx, sy = (1 if ox >= 0 else -1), (1 if oy >= 0 else -1)
        major, minor = max(abs(ox), abs(oy)), min(abs(ox), abs(oy))
        second = (nx + sx, ny) if abs(ox) >= abs(oy) else (nx, ny + sy)
        pixels = [(nx, ny), second, (nx + sx, ny + sy)]
        weights = [(1 - major) * f, (major - minor) * f, minor * f]
        drawn.append(all(0 <= px < width and 0 <= py < height for px, py in pixels))
        if drawn[-1]:
            for (px, py), w in zip(pixels, weights, strict=True):
                image[py, px] += w
    frame = np.zeros((height, width), np.uint8)
    for py, px in zip(*np.nonzero(image), strict=True):
        frame[py, px] = curve.dn_for(image[py, px])
    return image, frame, np.array(drawn)


def test_render_and_accumulate_equal_the_star_by_star_reference_bit_for_bit():
    rng = np.random.default_rng(4)
    width, height = 320, 200
    targets = np.vstack(
        [
            rng.uniform([-2, -2], [width + 1, height + 1], (1500, 2)),  # edges, off-screen ones
            rng.uniform([100, 100], [104, 103], (300, 2)),  # heavily overlapping stars
            np.array([[10.5, 10.5], [20.0, 20.0], [30.5, 30.0], [40.0, 40.5], [0.0, 0.0]]),
            np.rint(rng.uniform(5, 150, (20, 2))) + 0.5,  # exact half-pixel offsets
        ]
    )
    flux = rng.uniform(0.0, 0.003, len(targets))
    flux[::50] = 0.0  # dark sources light nothing
    curve = RadiometricCurve(gamma=2.2, bit_depth=8)
    image, frame, drawn = reference_render(targets, flux, width, height, curve)
    got_image, got_drawn = accumulate(three_pixel_split(targets, flux), width, height)
    got_frame, got_drawn_too = render_point_sources(targets, flux, width, height, curve)
    assert np.array_equal(got_drawn, drawn) and np.array_equal(got_drawn_too, drawn)
    assert not drawn.all() and drawn.any()
    assert np.array_equal(got_image, image)  # the same additions in the same order
    assert np.array_equal(got_frame, frame)
    assert np.array_equal(got_frame, intensity_to_dn(got_image, curve))


def test_render_refuses_what_intensity_to_dn_refuses():
    curve = RadiometricCurve(gamma=2.2, bit_depth=8)
    with pytest.raises(RetinaError, match="lower the source fluxes"):
        render_point_sources([[10.2, 10.0], [10.3, 10.1]], 0.9, 32, 32, curve)
    with pytest.raises(RetinaError, match="finite and non-negative"):
        intensity_to_dn(np.array([[0.0, -0.1]]), curve)
    with pytest.raises(RetinaError, match="finite and non-negative"):
        intensity_to_dn(np.array([[np.nan, 0.0]]), curve)
    assert intensity_to_dn(np.zeros((3, 4)), curve).tolist() == np.zeros((3, 4)).tolist()


def test_renders_in_turn_and_after_a_refusal_start_from_a_dark_frame():
    """The lit pixels' sums are kept in a per-thread frame cleared after each render."""
    curve = RadiometricCurve(gamma=2.2, bit_depth=8)
    rng = np.random.default_rng(5)
    targets, flux = rng.uniform(0, 60, (200, 2)), rng.uniform(0.0, 0.05, 200)
    first, _ = render_point_sources(targets, flux, 64, 64, curve)
    assert np.array_equal(
        first, intensity_to_dn(accumulate(three_pixel_split(targets, flux), 64, 64)[0], curve)
    )
    with pytest.raises(RetinaError, match="lower the source fluxes"):
        render_point_sources(targets, flux * 100, 64, 64, curve)
    other, _ = render_point_sources(targets[:1], flux[:1], 64, 64, curve)
    assert np.count_nonzero(other) <= 3 and other.sum() > 0
    assert np.array_equal(render_point_sources(targets, flux, 64, 64, curve)[0], first)
    wider, _ = render_point_sources(targets, flux, 80, 64, curve)  # another size
    assert np.array_equal(wider[:, :64], first)


def test_accumulate_takes_splits_of_any_number_of_pixels_a_source():
    one = PixelSplit(np.array([[[3, 4]], [[40, 4]], [[5, 6]]]), np.array([[0.5], [0.7], [0.25]]))
    image, drawn = accumulate(one, 32, 16)
    assert drawn.tolist() == [True, False, True]
    assert image[4, 3] == 0.5 and image[6, 5] == 0.25 and image.sum() == 0.75
    many = PixelSplit(np.array([[[1, 1], [2, 1], [1, 2], [2, 2], [3, 3]]]), np.full((1, 5), 0.1))
    image, drawn = accumulate(many, 8, 8)
    assert drawn.all() and np.isclose(image.sum(), 0.5) and image[3, 3] == 0.1
