"""Absolute radiometry on the twin: a pixel's irradiance at the camera pupil, read by the power
meter, graded against the twin's truth; a sky zero point in W/m^2 gives the stars the flux the
camera route gives them (the twin's camera has the quantum efficiency that route assumes)."""

import threading

import numpy as np
import pytest

from hardware.base import OperationCancelledError, RadiometerReading, RadiometricCurve
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import campaign_spec_from_dict, load_campaign_spec
from retina_gui.core.hil.campaign.sky import sky_radiometry
from retina_gui.core.hil.pupil_irradiance import (
    PATCH_PX,
    V0_W_M2,
    irradiance_per_pixel,
    measure_pupil_irradiance,
)
from retina_gui.core.hil.sky_scene import DEFAULT_QE

RESPONSE_E_PER_US = 14.0  # the sim profile's pixel at full scale, at the camera


@pytest.fixture(scope="module", params=[1, 3])
def bench(request):
    bench = load_bench("sim", seed=request.param)
    yield bench
    bench.close()


def true_w_m2_per_pixel(bench, dn=255, side=PATCH_PX):
    frame = np.zeros((bench.display.height, bench.display.width), np.uint8)
    x0, y0 = (bench.display.width - side) // 2, (bench.display.height - side) // 2
    frame[y0 : y0 + side, x0 : x0 + side] = dn
    power = truth.pupil_power_w(bench, frame, bench.display.brightness)
    area = np.pi * (bench.radiometer.aperture_mm * 0.5e-3) ** 2
    return power / area / side**2 / float(truth.display_response(bench, dn))


def test_irradiance_per_pixel_of_a_reading():
    curve = RadiometricCurve(2.0, 8)
    reading = RadiometerReading(1.0e-6 + 2e-9, 10.0, 550.0, 0.0)
    # (1 uW / (pi 5 mm^2)) / 1000 pixels / (127.5/255)^2 = 0.0509 W/m^2 per pixel at full scale
    value = irradiance_per_pixel(reading, 2e-9, 1000, 127.5, curve)
    assert value == pytest.approx(1e-6 / (np.pi * 25e-6) / 1000 / 0.25)
    with pytest.raises(RetinaError, match="gives no light"):
        irradiance_per_pixel(reading, 0.0, 1000, 0, curve)


def test_a_pixel_at_the_pupil_against_the_truth(bench):
    measured = measure_pupil_irradiance(bench)
    expected = true_w_m2_per_pixel(bench)
    assert 1e-8 < expected < 1e-6  # ~0.13 uW/m^2 a pixel: the patch sends 0.34 uW in the pupil
    assert measured.w_m2_per_pixel == pytest.approx(expected, rel=2e-3)
    assert measured.relative_spread < 2e-3 and measured.dn == 255
    assert not bench.display.current_frame().any()  # the screen is left dark


def test_at_half_brightness_and_mid_grey_with_the_true_curve(bench):
    class TrueCurve(RadiometricCurve):
        def radiance(self, dn):
            return truth.display_response(bench, dn)

    curve = TrueCurve(bench.display.radiometry.gamma, 8)
    bench.display.set_brightness(0.5)
    try:
        measured = measure_pupil_irradiance(bench, curve, dn=128)
        expected = true_w_m2_per_pixel(bench, dn=128)
    finally:
        bench.display.set_brightness(1.0)
    assert measured.brightness == 0.5
    assert measured.w_m2_per_pixel == pytest.approx(expected, rel=3e-3)
    # the nominal curve misreads mid grey by the panel's gamma error (1.4-3.4 %)
    nominal = measure_pupil_irradiance(bench, dn=128).w_m2_per_pixel
    assert abs(nominal / measured.w_m2_per_pixel / 2 - 1) > 0.01


def test_a_zero_point_in_watts_gives_the_camera_routes_flux(bench):
    spec = load_campaign_spec("resources/campaigns/sky.toml").to_dict()
    physical = campaign_spec_from_dict(spec | {"sky": spec["sky"] | {"zero_point_w_m2": V0_W_M2}})
    camera = campaign_spec_from_dict(spec | {"sky": spec["sky"] | {"qe": DEFAULT_QE}})
    by_meter = sky_radiometry(bench, physical, RESPONSE_E_PER_US)
    by_camera = sky_radiometry(bench, camera, RESPONSE_E_PER_US)
    flux = by_meter.display_flux([0.0, 6.0])
    assert flux == pytest.approx(by_camera.display_flux([0.0, 6.0]), rel=5e-3)
    # and against the truth: a magnitude-0 star's irradiance over one pixel's
    assert flux[0] == pytest.approx(V0_W_M2 / true_w_m2_per_pixel(bench), rel=3e-3)
    assert physical.to_dict()["sky"]["zero_point_w_m2"] == V0_W_M2
    assert "zero_point_w_m2" not in camera.to_dict()["sky"]


def test_bad_requests_say_what_to_do(bench):
    spec = load_campaign_spec("resources/campaigns/sky.toml").to_dict()
    both = spec["sky"] | {"zero_point_w_m2": V0_W_M2, "zero_point_e_per_s": 1e6}
    with pytest.raises(RetinaError, match="keep one of them"):
        campaign_spec_from_dict(spec | {"sky": both})
    with pytest.raises(RetinaError, match="does not fit"):
        measure_pupil_irradiance(bench, patch_px=5000)
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(OperationCancelledError):
        measure_pupil_irradiance(bench, cancel=cancel)
    assert not bench.display.current_frame().any()
    meter, bench.radiometer = bench.radiometer, None
    try:
        with pytest.raises(RetinaError, match=r"no power meter: add a \[radiometer\]"):
            measure_pupil_irradiance(bench)
    finally:
        bench.radiometer = meter
