"""The simulated OLED microdisplay: keeps the shown frame for the twin's camera."""

from __future__ import annotations

from hardware.display_base import DisplayBase


class SimDisplay(DisplayBase):
    """A 1920 x 1200 OLED panel (by default) with no backlight leakage; frames are DN images.
    Its luminance control scales every pixel's radiance (the twin reads `brightness`)."""

    brightness_control = True
