"""The simulated power meter at the camera pupil: a photodiode sensor behind the pupil's aperture.

It reads the light the shown frame sends into the pupil (SimTwin.pupil_rate) in watts: the
camera's photo-electron rate turned into photons by the sensor's quantum efficiency at the panel's
effective wavelength, and into watts by the photon energy. Like a Thorlabs S120C on a PM100 it
adds a dark offset (until zeroed), noise of 0.1 % of the reading plus 20 pW, both falling with
the square root of the samples averaged, and reads the power scaled by the responsivity error
of a wrong wavelength setting (a silicon photodiode's responsivity grows about linearly with the
wavelength in the visible).
"""

from __future__ import annotations

import numpy as np

from hardware.base import HardwareError, RadiometerReading
from hardware.checks import check_count, check_setting
from hardware.display_base import DisplayBase
from hardware.sim.clock import SimClock
from hardware.sim.twin import SimTwin

PLANCK_J_S, LIGHT_M_S = 6.62607015e-34, 299792458.0
PANEL_WAVELENGTH_NM = 550.0  # the simulated OLED's effective wavelength
CAMERA_QE = 0.6  # the simulated camera's quantum efficiency there
WAVELENGTH_RANGE_NM = (400.0, 1100.0)  # an S120C's
RELATIVE_NOISE, FLOOR_NOISE_W = 1e-3, 2e-11  # per sample
DARK_RANGE_W = (1e-9, 5e-9)
MAX_AVERAGES = 10000


def watts_per_rate(wavelength_nm: float = PANEL_WAVELENGTH_NM, qe: float = CAMERA_QE) -> float:
    """Optical power (W) that gives the camera one photo-electron per microsecond."""
    photon_j = PLANCK_J_S * LIGHT_M_S / (wavelength_nm * 1e-9)
    return 1e6 * photon_j / qe


class SimRadiometer:
    """The twin's power meter; its aperture is the camera pupil."""

    def __init__(
        self,
        name: str,
        twin: SimTwin,
        display: DisplayBase,
        clock: SimClock,
        rng: np.random.Generator,
        wavelength_nm: float,
        averages: int,
    ) -> None:
        self.name, self._twin, self._display, self._clock, self._rng = (
            name, twin, display, clock, rng,
        )  # fmt: skip
        self.aperture_mm = twin.camera.pupil_mm
        self.dark_w = float(rng.uniform(*DARK_RANGE_W))
        self._zero_w = 0.0
        self._closed = False
        self.set_wavelength(wavelength_nm)
        self.set_averages(averages)

    @property
    def wavelength_nm(self) -> float:
        return self._wavelength

    def set_wavelength(self, wavelength_nm: float) -> None:
        device, limits = f"power meter '{self.name}'", WAVELENGTH_RANGE_NM
        self._wavelength = check_setting(device, "wavelength_nm", wavelength_nm, limits)

    def set_averages(self, count: int) -> None:
        check_count(f"power meter '{self.name}'", "averages", count, (1, MAX_AVERAGES))
        self.averages = count

    def _sensed_w(self) -> float:
        """What the sensor reports before zeroing and noise: dark plus the pupil's light."""
        if self._closed:
            raise HardwareError(f"power meter '{self.name}' is closed; open the bench again")
        d = self._display
        rate = self._twin.pupil_rate(d.current_frame(), d.bit_depth, d.brightness)
        light = rate * watts_per_rate() * PANEL_WAVELENGTH_NM / self._wavelength
        return light + self.dark_w

    def _noise(self, watts: float) -> float:
        sigma = np.hypot(RELATIVE_NOISE * watts, FLOOR_NOISE_W) / np.sqrt(self.averages)
        return float(self._rng.normal(0.0, sigma))

    def read(self) -> RadiometerReading:
        sensed = self._sensed_w()
        watts = sensed - self._zero_w + self._noise(sensed)
        return RadiometerReading(watts, self.aperture_mm, self._wavelength, self._clock.now())

    def zero(self) -> None:
        sensed = self._sensed_w()
        self._zero_w = sensed + self._noise(sensed)

    def close(self) -> None:
        self._closed = True
