"""The twin's power meter reads the light the shown frame sends into the camera pupil, graded
against the twin's truth (true radiance, emission and exact vignetting of every lit pixel)."""

import numpy as np
import pytest

from hardware.base import HardwareError, Radiometer, SettingError
from hardware.profile import load_bench
from hardware.sim import truth


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=2)
    yield bench
    bench.close()


def patch(bench, dn, x0, y0, size=160):
    frame = np.zeros((bench.display.height, bench.display.width), np.uint8)
    frame[y0 : y0 + size, x0 : x0 + size] = dn
    return frame


def test_the_sim_profile_has_a_meter_at_the_pupil(bench):
    meter = bench.radiometer
    assert isinstance(meter, Radiometer) and meter.wavelength_nm == 550.0
    assert meter.aperture_mm == pytest.approx(25.0 / 2.8)  # the camera pupil, f / F#
    bench.display.show(patch(bench, 0, 0, 0))
    dark = meter.read().watts  # nothing shown: the dark offset alone
    assert 1e-9 <= dark <= 5e-9


@pytest.mark.parametrize("dn, x0, y0", [(255, 880, 520), (128, 880, 520), (200, 0, 0)])
def test_a_zeroed_reading_is_the_true_power_into_the_pupil(bench, dn, x0, y0):
    meter = bench.radiometer
    bench.display.show(patch(bench, 0, 0, 0))
    meter.zero()
    frame = patch(bench, dn, x0, y0)
    bench.display.show(frame)
    readings = [meter.read().watts for _ in range(4)]
    expected = truth.pupil_power_w(bench, frame)
    # a 160 px patch at full scale sends ~0.2 uW; noise is 0.1 % / sqrt(100 samples)
    assert 1e-8 < expected < 1e-6
    assert np.mean(readings) == pytest.approx(expected, rel=2e-3)
    assert 1e-5 < np.std(readings) / expected < 5e-4


def test_brightness_and_a_wrong_wavelength_scale_the_reading(bench):
    meter = bench.radiometer
    frame = patch(bench, 255, 880, 520)
    bench.display.show(patch(bench, 0, 0, 0))
    meter.zero()
    bench.display.show(frame)
    full = meter.read().watts
    bench.display.set_brightness(0.25)
    try:
        assert meter.read().watts == pytest.approx(0.25 * full, rel=2e-3)
    finally:
        bench.display.set_brightness(1.0)
    meter.set_wavelength(633.0)  # the panel's light at 550 nm, read as 633 nm light
    try:
        assert meter.read().watts == pytest.approx(full * 550.0 / 633.0, rel=2e-3)
    finally:
        meter.set_wavelength(550.0)
    with pytest.raises(SettingError, match=r"wavelength_nm 1550 is outside"):
        meter.set_wavelength(1550.0)


def test_a_closed_meter_refuses_to_read():
    bench = load_bench("sim", seed=2)
    bench.close()
    with pytest.raises(HardwareError, match="closed"):
        bench.radiometer.read()
