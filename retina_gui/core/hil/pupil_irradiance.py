"""Absolute radiometry at the camera pupil: what one display pixel delivers there, in W/m^2.

A power meter behind an aperture of the camera pupil's size (the bench's [radiometer]) reads a
flat display patch and the dark screen; the patch's power over the aperture's area, shared by its
pixels and divided by their relative radiance, is the irradiance at the pupil of one pixel at full
scale. A star's irradiance at the pupil (its magnitude against a zero point in W/m^2) over that
is the display flux that shows it, with no assumption about the camera's quantum efficiency.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from hardware.base import Bench, DisplayCurve, OperationCancelledError, RadiometerReading
from retina_gui.core.errors import RetinaError

PATCH_PX = 200  # side of the flat patch, at the screen's centre (the unvignetted field)
READINGS = 5  # meter readings of the patch (and of the dark screen)
SETTLE_S = 0.3  # after a new frame: the panel's switch and the meter's averaging window
# irradiance of a V = 0 star over the V band (Bessell 1998: 3.63e-9 erg/s/cm^2/A at 5500 A,
# 880 A wide): 3.19e-9 W/m^2, the physical twin of sky_scene.V0_PHOTONS_PER_S_CM2
V0_W_M2 = 3.63e-9 * 880 * 1e-3


def irradiance_per_pixel(
    patch: RadiometerReading, dark_w: float, pixels: int, dn: int, curve: DisplayCurve
) -> float:
    """W/m^2 at the pupil from one display pixel at relative radiance 1 (full scale), from a
    reading of a flat patch of `pixels` pixels at `dn` and the dark screen's power."""
    radiance = float(curve.radiance(dn))
    if pixels <= 0 or radiance <= 0:
        raise RetinaError(
            f"a flat patch of {pixels} pixels at DN {dn} gives no light; use a lit patch"
        )
    area_m2 = np.pi * (patch.aperture_mm * 0.5e-3) ** 2
    return (patch.watts - dark_w) / area_m2 / pixels / radiance


@dataclass(frozen=True)
class PupilIrradiance:
    """One pixel's irradiance at the pupil at full scale, measured at a display brightness."""

    w_m2_per_pixel: float
    relative_spread: float  # standard deviation of the patch readings over their mean signal
    patch_px: int
    dn: int
    brightness: float
    wavelength_nm: float
    aperture_mm: float

    def display_flux(self, irradiance_w_m2: np.ndarray | float) -> np.ndarray:
        """Relative display flux (1: one pixel at full scale) that gives this irradiance."""
        return np.asarray(irradiance_w_m2, dtype=np.float64) / self.w_m2_per_pixel


def _readings(
    bench: Bench, frame: np.ndarray, count: int, cancel: threading.Event | None
) -> list[RadiometerReading]:
    bench.display.show(frame)
    bench.wait(SETTLE_S, cancel)
    return [bench.radiometer.read() for _ in range(count)]


def measure_pupil_irradiance(
    bench: Bench,
    curve: DisplayCurve | None = None,
    dn: int | None = None,
    patch_px: int = PATCH_PX,
    readings: int = READINGS,
    cancel: threading.Event | None = None,
) -> PupilIrradiance:
    """Read the bench's power meter on the dark screen and on a flat centred patch at `dn` (full
    scale by default, where every curve gives 1; `curve` is the display's, its nominal one by
    default); the screen is dark again after. OperationCancelledError when `cancel` is set."""
    meter, display = bench.radiometer, bench.display
    if meter is None:
        raise RetinaError(
            f"bench '{bench.name}' has no power meter: add a [radiometer] table to its profile "
            '(driver = "pm100" for a Thorlabs PM100 at the camera pupil)'
        )
    curve = display.radiometry if curve is None else curve
    dn = curve.dn_max if dn is None else int(dn)
    if not 0 < dn <= curve.dn_max or not 0 < patch_px <= min(display.width, display.height):
        raise RetinaError(
            f"a patch of {patch_px} px at DN {dn} does not fit this display "
            f"({display.width} x {display.height}, DN 1..{curve.dn_max}); choose one that does"
        )
    dtype = np.uint8 if display.bit_depth <= 8 else np.uint16
    dark = np.zeros((display.height, display.width), dtype)
    lit = dark.copy()
    x0, y0 = (display.width - patch_px) // 2, (display.height - patch_px) // 2
    lit[y0 : y0 + patch_px, x0 : x0 + patch_px] = dn
    try:
        dark_w = float(np.mean([r.watts for r in _readings(bench, dark, readings, cancel)]))
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError("pupil irradiance measurement cancelled")
        patch = _readings(bench, lit, readings, cancel)
    finally:
        display.show(dark)
    watts = np.array([r.watts for r in patch])
    signal = float(watts.mean()) - dark_w
    if not signal > 0:
        raise RetinaError(
            f"the power meter read no more on the lit patch than on the dark screen "
            f"({signal:.3g} W); check that its sensor sits at the camera pupil and the "
            "display is on"
        )
    mean = RadiometerReading(float(watts.mean()), patch[0].aperture_mm, patch[0].wavelength_nm, 0)
    value = irradiance_per_pixel(mean, dark_w, patch_px * patch_px, dn, curve)
    return PupilIrradiance(
        value, float(watts.std()) / signal, patch_px, dn, display.brightness,
        patch[0].wavelength_nm, patch[0].aperture_mm,
    )  # fmt: skip
