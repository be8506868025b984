"""The simulated temperature probe: steady, or a sinusoidal cycle when the profile asks for one."""

from __future__ import annotations

import numpy as np

from hardware.base import HardwareError, TemperatureReading
from hardware.sim.clock import SimClock


class SimProbe:
    def __init__(
        self, name: str, celsius: float, amplitude_c: float, period_s: float, clock: SimClock
    ) -> None:
        self.name, self._celsius, self._amplitude, self._period = (
            name,
            celsius,
            amplitude_c,
            period_s,
        )
        self._clock = clock
        self._closed = False

    def true_celsius(self, time_s: float) -> float:
        return self._celsius + self._amplitude * float(np.sin(2.0 * np.pi * time_s / self._period))

    def read(self) -> TemperatureReading:
        if self._closed:
            raise HardwareError(f"probe '{self.name}' is closed; open the bench again")
        now = self._clock.now()
        return TemperatureReading(round(self.true_celsius(now), 2), now)

    def close(self) -> None:
        self._closed = True
