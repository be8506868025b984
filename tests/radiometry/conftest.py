"""The radiometry measured once on the seed-1 sim bench, shared by the package's tests (the
characterisation's own and the radiometric validation's)."""

import pytest

from hardware.profile import load_bench
from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.radiometry.measure_emission import EmissionSettings
from retina_gui.core.radiometry.measure_response import ResponseSettings
from retina_gui.core.radiometry.pipeline import measure_radiometry

SEED = 1
FAST = ResponseSettings(knots_dn=(1, 3, 10, 30, 90, 255), repeats=1, dark_frames=1)
# 200 x 160 px: every pattern, room for the validation's sources and patches
REGION = ScreenRegion(840.0, 440.0, 1039.0, 599.0)


@pytest.fixture(scope="package")
def calibrated(seed1_calibration):
    """The seed-1 bench and the suite's calibration of it."""
    bench = load_bench("sim", seed=SEED)
    yield bench, seed1_calibration
    bench.close()


@pytest.fixture(scope="package")
def measured(calibrated):
    """One radiometric characterisation, quick: 6 DN, one grab each, a 200 x 160 px map measured
    with 2.5-sigma apertures (169-225 patterns, fewer than 3 sigma takes)."""
    bench, calibration = calibrated
    exposure = bench.camera.exposure_us
    run = measure_radiometry(
        bench,
        calibration,
        "sim",
        response_settings=FAST,
        emission_settings=EmissionSettings(region=REGION, box_sigmas=2.5),
        calibration_sha256="0" * 64,
    )
    assert bench.camera.exposure_us == exposure  # put back
    return run
