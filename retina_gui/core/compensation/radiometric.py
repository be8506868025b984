"""Radiometric compensation with a measured Radiometry (issue 15, item 2): each lit pixel's
wanted radiance is divided by that pixel's relative emission (the panel's fixed pattern) and
mapped to DN through the measured display response instead of the nominal gamma, so a shown
source's flux is right, not only its position.

Point sources (the three-pixel split, paper section 5.3) are rounded pixel by pixel, each
pixel's radiance shortfall (measured response) carried to the source's next pixel, so the sum
stays on the requested flux to the last pixel's rounding. Whole images (the pixelic remap, 5.1)
are remapped in radiance, then divided by the map: a flat field becomes flat on the camera.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from hardware.base import DisplayCurve
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import lit_intensity_to_dn
from retina_gui.core.radiometry.radiometric_file import Radiometry


def emission_at(radiometry: Radiometry, pixels: NDArray[np.integer]) -> NDArray[np.float64]:
    """Relative emission of these integer screen pixels (..., 2), 1 without a map."""
    pixels = np.asarray(pixels)
    if radiometry.emission is None:
        return np.ones(pixels.shape[:-1])
    return radiometry.emission.at(pixels.reshape(-1, 2)).reshape(pixels.shape[:-1])


def emission_frame(radiometry: Radiometry, width: int, height: int) -> NDArray[np.float32]:
    """The relative emission of every pixel of a width x height screen (1 outside the map)."""
    frame = np.ones((height, width), np.float32)
    emission = radiometry.emission
    if emission is not None:
        rows, cols = emission.shape
        x1, y1 = min(emission.x0 + cols, width), min(emission.y0 + rows, height)
        inside = emission.values[: y1 - emission.y0, : x1 - emission.x0]
        frame[emission.y0 : y1, emission.x0 : x1] = inside
    return frame


def carried_dn(
    intensity: NDArray[np.floating], emission: NDArray[np.floating], curve: DisplayCurve
) -> NDArray[np.integer]:
    """DN of each source's pixels (N, k) showing relative intensities (N, k) on pixels of these
    emissions: rounded brightest first, each pixel's emitted shortfall (intensity - emission x
    radiance of its DN) carried to the next, so the faintest pixel's fine steps take the rest;
    RetinaError when a pixel needs more than DN max."""
    wanted = np.asarray(intensity, dtype=np.float64) / emission
    brightest = float(wanted.max(initial=0.0))
    if brightest > 1.0 + 1e-9:
        raise RetinaError(
            f"the brightest pixel needs {brightest:.3g} x the display's maximum radiance (its "
            "emission is below nominal); lower the source fluxes"
        )
    order = np.argsort(-wanted, axis=1, kind="stable")
    dn = np.zeros(wanted.shape, dtype=curve.dn_for(0.0).dtype)
    carry = np.zeros(wanted.shape[0])
    rows = np.arange(wanted.shape[0])
    for k in order.T:
        share, shine = intensity[rows, k], emission[rows, k]
        dn[rows, k] = curve.dn_for(np.clip((share + carry) / shine, 0.0, 1.0))
        carry += share - shine * curve.radiance(dn[rows, k])
    return dn


def radiometric_sources_dn(
    pixels: NDArray[np.int64],
    intensity: NDArray[np.float64],
    drawn: NDArray[np.bool_],
    shape: tuple[int, int],
    radiometry: Radiometry,
) -> NDArray[np.integer]:
    """Display frame (DN) of split sources (pixels (N, k, 2), intensities (N, k)) whose `drawn`
    ones are lit: sources sharing no pixel with another rounded with carried_dn, pixels shared
    by several sources each set from their summed intensity."""
    height, width = shape
    pixels, intensity = pixels[drawn], intensity[drawn]
    flat = pixels[..., 1] * width + pixels[..., 0]
    emission = emission_at(radiometry, pixels)
    users = np.bincount(flat.ravel(), minlength=width * height)
    alone = (users[flat] == 1).all(axis=1)
    shared = flat[~alone].ravel()
    total = np.bincount(shared, weights=intensity[~alone].ravel(), minlength=width * height)
    wanted = total[shared] / emission[~alone].ravel()
    frame = lit_intensity_to_dn(shared, wanted, shape, radiometry.response)
    frame.ravel()[flat[alone].ravel()] = carried_dn(
        intensity[alone], emission[alone], radiometry.response
    ).ravel()
    return frame


class RadiometricCompensator:
    """Whole display images remapped through the calibration and shown at the right radiance:
    DN -> relative radiance (the `nominal` curve the image was made for), the pixelic remap,
    divided by the emission map, -> DN through the measured response (clipped at DN max)."""

    def __init__(
        self,
        calibration: Calibration,
        radiometry: Radiometry,
        nominal: DisplayCurve,
        interpolation: int = cv2.INTER_LINEAR,
    ) -> None:
        if radiometry.response.bit_depth != nominal.bit_depth:
            raise RetinaError(
                f"the radiometry is of a {radiometry.response.bit_depth}-bit display, the image "
                f"is for a {nominal.bit_depth}-bit one: measure this display (`retina radiometry`)"
            )
        self.remap = PixelicCompensator(calibration, interpolation)
        self.radiometry, self.nominal = radiometry, nominal
        self.emission = emission_frame(radiometry, self.remap.width, self.remap.height)

    def apply(self, image: NDArray[np.integer]) -> NDArray[np.integer]:
        """The compensated frame (DN of the display's bit depth) of a one-channel DN image."""
        image = np.asarray(image)
        if image.ndim != 2 or image.dtype.kind != "u" or image.max(initial=0) > self.nominal.dn_max:
            raise RetinaError(
                f"a radiometric compensation takes a one-channel image of {self.nominal.bit_depth}"
                f"-bit display levels, not a {image.dtype} array of shape {image.shape}: render "
                "the scene as the display's grey levels"
            )
        radiance = self.remap.apply(self.nominal.radiance(image).astype(np.float32))
        return self.radiometry.response.dn_for(radiance / self.emission)
