"""The display's luminance control: the twin's panel scales every pixel's light with it; a panel
without one refuses any level but full, naming the fix."""

import numpy as np
import pytest

from hardware.base import HardwareError
from hardware.display_base import DisplayBase
from hardware.profile import load_bench


def test_the_twins_brightness_scales_the_light_the_camera_gets():
    bench = load_bench("sim", seed=3)
    try:
        frame = np.zeros((bench.display.height, bench.display.width), np.uint8)
        frame[500:700:40, 800:1100:40] = 255
        bench.show(frame)
        bench.camera.set_exposure(5000.0)  # the brightest dot well below full scale
        dark = bench.camera.preset.noise.dark_level_dn
        light = []
        for level in (1.0, 0.25):
            bench.display.set_brightness(level)
            data = bench.camera.grab().data.astype(float)
            light.append(data.sum() - dark * data.size)  # the dots' light, above the dark level
        full, quarter = light
        assert quarter / full == pytest.approx(0.25, rel=0.02)
        assert bench.display.brightness == 0.25
        with pytest.raises(HardwareError, match=r"outside 0.001..1"):
            bench.display.set_brightness(1.5)
    finally:
        bench.close()


def test_a_panel_without_a_control_stays_at_full_brightness():
    display = DisplayBase("HDMI panel", 64, 48, 0.01, 8, 2.2)
    display.set_brightness(1.0)  # full is where it is
    with pytest.raises(HardwareError, match="no brightness control.*neutral-density filter"):
        display.set_brightness(0.1)
    assert display.brightness == 1.0
