"""What every display driver shares: the panel's attributes, frame checks, the shown frame."""

from __future__ import annotations

import numpy as np

from hardware.base import HardwareError, RadiometricCurve
from hardware.checks import check_display_frame

MIN_BRIGHTNESS = 1e-3


class DisplayBase:
    """Drivers subclass this and implement _present(frame) to put a checked frame on the panel;
    one whose panel has a luminance control sets brightness_control and implements
    _apply_brightness(level)."""

    brightness_control = False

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
        self.brightness = 1.0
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

    def _apply_brightness(self, level: float) -> None:
        """Set the panel's luminance (the drivers with a control)."""

    def set_brightness(self, level: float) -> None:
        if not self.brightness_control:
            if level == 1.0:
                return
            raise HardwareError(
                f"display '{self.name}' has no brightness control: keep it at full brightness "
                "and fit a neutral-density filter in front of the screen to dim it"
            )
        if not MIN_BRIGHTNESS <= level <= 1.0:
            raise HardwareError(
                f"display brightness {level!r} is outside {MIN_BRIGHTNESS:g}..1 (of full): "
                "choose a level in that range"
            )
        self._apply_brightness(float(level))
        self.brightness = float(level)

    def current_frame(self) -> np.ndarray:
        return self._frame.copy()

    def close(self) -> None:
        self._closed = True
