"""What every display driver shares: the panel's attributes, frame checks, the shown frame."""

from __future__ import annotations

import numpy as np

from hardware.base import HardwareError, RadiometricCurve
from hardware.checks import check_display_frame


class DisplayBase:
    """Drivers subclass this and implement _present(frame) to put a checked frame on the panel."""

    def __init__(
        self,
        name: str,
        width: int,
        height: int,
        pixel_pitch_mm: float,
        bit_depth: int,
        nominal_gamma: float,
    ) -> None:
        self.name, self.width, self.height = name, width, height
        self.pixel_pitch_mm, self.bit_depth = pixel_pitch_mm, bit_depth
        self.radiometry = RadiometricCurve(nominal_gamma, bit_depth)
        self.frame_counter = 0
        self._frame = np.zeros((height, width), np.uint8 if bit_depth <= 8 else np.uint16)
        self._closed = False

    def _present(self, frame: np.ndarray) -> None:
        """Draw the frame (nothing to draw for the simulated panel)."""

    def show(self, frame: np.ndarray) -> None:
        if self._closed:
            raise HardwareError(f"display '{self.name}' is closed; open the bench again")
        check_display_frame(frame, self.name, self.width, self.height, self.bit_depth)
        self._frame = np.ascontiguousarray(frame).copy()
        self._present(self._frame)
        self.frame_counter += 1

    def current_frame(self) -> np.ndarray:
        return self._frame.copy()

    def close(self) -> None:
        self._closed = True
