"""Compensation with a measured radiometry: each lit pixel divided by its emission and mapped
through the measured response, so a source's shown flux (sum of emission x true radiance) is the
requested one; without a radiometry, today's frames bit for bit."""

import numpy as np
import pytest
from numpy.typing import NDArray

from hardware.base import RadiometricCurve
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.compensation.radiometric import (
    RadiometricCompensator,
    carried_dn,
    emission_frame,
)
from retina_gui.core.compensation.subpixel import (
    accumulate,
    render_point_sources,
    three_pixel_split,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import intensity_to_dn
from retina_gui.core.radiometry.emission import EmissionMap
from retina_gui.core.radiometry.radiometric_file import CameraLinearity, Radiometry
from retina_gui.core.radiometry.response import DisplayResponse

from .test_compensation import calibration  # noqa: F401  (the synthetic facility's fixture)

NOMINAL = RadiometricCurve(2.2, 8)
TRUE = RadiometricCurve(2.15, 8)  # the panel as it is: 1-9 % off the nominal gamma
WIDTH, HEIGHT = 640, 400


def panel(seed: int = 3, x0: int = 20, y0: int = 10) -> tuple[NDArray, Radiometry]:
    """A 3 % RMS fixed pattern over most of the screen and a radiometry that measured it (and the
    true curve) exactly: (the full-screen emission, the Radiometry)."""
    rng = np.random.default_rng(seed)
    values = (1 + 0.03 * rng.standard_normal((HEIGHT - 2 * y0, WIDTH - 2 * x0))).astype(np.float32)
    dn = np.array([1, 2, 4, 8, 16, 32, 64, 128, 255], float)
    response = DisplayResponse(8, dn, TRUE.radiance(dn), np.zeros_like(dn))
    emission = EmissionMap(x0, y0, values, np.full_like(values, 0.003))
    radiometry = Radiometry(response, CameraLinearity(64.0, 1.0, 0.0, 3800.0), emission)
    return emission_frame(radiometry, WIDTH, HEIGHT), radiometry


def shown_flux(frame: NDArray, split, truth_emission: NDArray) -> NDArray:
    """Each source's flux as the panel emits it: its pixels' emission x true radiance."""
    x, y = split.pixels[..., 0], split.pixels[..., 1]
    return (truth_emission[y, x] * TRUE.radiance(frame[y, x])).sum(axis=1)


def sources(count: int, seed: int = 5) -> tuple[NDArray, NDArray]:
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(40, 600, 8.0), np.arange(30, 370, 8.0))
    grid = np.column_stack([x.ravel(), y.ravel()])[:count]
    targets = grid + rng.uniform(-0.5, 0.5, grid.shape)
    return targets, np.exp(rng.uniform(np.log(0.01), np.log(0.8), len(targets)))


def error_rms(flux: NDArray, requested: NDArray) -> float:
    ratio = flux / requested
    return float(np.sqrt(np.mean((ratio / np.median(ratio) - 1) ** 2)))


def test_without_a_radiometry_the_frame_is_todays_bit_for_bit():
    targets, flux = sources(2000)
    today = intensity_to_dn(accumulate(three_pixel_split(targets, flux), WIDTH, HEIGHT)[0], NOMINAL)
    frame, drawn = render_point_sources(targets, flux, WIDTH, HEIGHT, NOMINAL)
    again, _ = render_point_sources(targets, flux, WIDTH, HEIGHT, NOMINAL, None)
    assert drawn.all() and frame.dtype == today.dtype
    assert np.array_equal(frame, today) and np.array_equal(again, today)


def test_sources_through_the_radiometry_emit_their_requested_flux():
    truth, radiometry = panel()
    targets, flux = sources(2000)
    split = three_pixel_split(targets, flux)
    nominal, _ = render_point_sources(targets, flux, WIDTH, HEIGHT, NOMINAL)
    measured, drawn = render_point_sources(targets, flux, WIDTH, HEIGHT, NOMINAL, radiometry)
    assert drawn.all()
    nominal_error = error_rms(shown_flux(nominal, split, truth), flux)
    measured_error = error_rms(shown_flux(measured, split, truth), flux)
    print(f"flux error RMS: nominal {nominal_error:.2%}, measured {measured_error:.2%}")
    assert measured_error < 0.004 and nominal_error > 0.025
    # the carried rounding keeps each source on its flux to its last pixel's step, a plain
    # rounding of the same wanted radiances does not
    wanted = split.intensities / truth[split.pixels[..., 1], split.pixels[..., 0]]
    plain = radiometry.response.dn_for(wanted)
    plain_flux = (truth[split.pixels[..., 1], split.pixels[..., 0]] * TRUE.radiance(plain)).sum(1)
    assert error_rms(plain_flux, flux) > 1.5 * measured_error


def test_sources_sharing_pixels_are_set_from_their_summed_intensity():
    truth, radiometry = panel()
    targets = np.array([[100.2, 100.1], [100.4, 100.3], [200.0, 150.6]])
    frame, _ = render_point_sources(targets, 0.3, WIDTH, HEIGHT, NOMINAL, radiometry)
    image, _ = accumulate(three_pixel_split(targets[:2], 0.3), WIDTH, HEIGHT)
    lit = np.nonzero(image)
    expected = radiometry.response.dn_for(image[lit] / truth[lit])
    assert np.array_equal(frame[lit], expected)
    shared_flux = (truth[lit] * TRUE.radiance(frame[lit])).sum()
    assert shared_flux == pytest.approx(0.6, rel=0.01)
    with pytest.raises(RetinaError, match="lower the source fluxes"):
        render_point_sources([[300.0, 200.0]], 1.0, WIDTH, HEIGHT, NOMINAL, radiometry)


def test_carried_rounding_hands_each_shortfall_to_the_next_pixel():
    intensity = np.array([[0.1, 0.02, 0.0]])
    emission = np.ones((1, 3))
    dn = carried_dn(intensity, emission, TRUE)
    assert dn[0, 0] == TRUE.dn_for(0.1) and dn[0, 2] > 0  # the zero-weight pixel takes the rest
    carried = abs(TRUE.radiance(dn[0]).sum() - 0.12)
    plain = abs(TRUE.radiance(TRUE.dn_for(intensity[0])).sum() - 0.12)
    assert carried < 5e-5 < 1e-4 < plain


def test_a_flat_image_through_the_radiometry_is_flat_on_the_panel(calibration):  # noqa: F811
    truth, radiometry = panel(x0=0, y0=0)
    image = np.full((HEIGHT, WIDTH), 120, np.uint8)
    wanted = NOMINAL.radiance(120)
    compensated = RadiometricCompensator(calibration, radiometry, NOMINAL).apply(image)
    remapped = PixelicCompensator(calibration).apply(image)
    inner = (slice(40, -40), slice(40, -40))  # away from the remap's black border
    emitted = truth[inner] * TRUE.radiance(compensated[inner])
    plain = truth[inner] * TRUE.radiance(remapped[inner])
    assert abs(emitted.mean() / wanted - 1) < 0.002 and abs(plain.mean() / wanted - 1) > 0.02
    assert emitted.std() / emitted.mean() < 0.012 < 0.025 < plain.std() / plain.mean()
    with pytest.raises(RetinaError, match="one-channel image"):
        RadiometricCompensator(calibration, radiometry, NOMINAL).apply(image.astype(np.float32))
