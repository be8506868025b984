"""The bench radiometry measured on the simulated bench, graded against the twin's truth: the
display curve within 0.5 % of the true one over DN 10-255 (the nominal gamma is 15 % off at
DN 10), the emission map within 1 % RMS per pixel of the panel's fixed pattern (3 % RMS)."""

import threading

import numpy as np
import pytest

from hardware.base import OperationCancelledError, RadiometricCurve
from hardware.sim import truth
from retina_gui.core.radiometry.measure_emission import EmissionSettings, measure_emission
from retina_gui.core.radiometry.measure_response import measure_response
from retina_gui.core.radiometry.radiometric_file import load_radiometry, save_radiometry

from .conftest import FAST, REGION, SEED


def test_the_measured_curve_is_the_true_one_within_half_a_percent(calibrated, measured):
    bench = calibrated[0]
    radiometry = measured.radiometry
    dn = np.arange(10, 256, dtype=float)
    true = truth.display_response(bench, dn)
    error = np.max(np.abs(radiometry.response.radiance(dn) / true - 1))
    nominal = np.max(np.abs(RadiometricCurve(2.2, 8).radiance(dn) / true - 1))
    print(f"seed {SEED}: response error {100 * error:.3f} %, nominal gamma's {100 * nominal:.1f} %")
    assert error <= 0.005 < nominal
    nominal_curve = RadiometricCurve(2.2, 8)
    from_nominal = np.max(np.abs(true / nominal_curve.radiance(dn) - 1))
    stats = radiometry.statistics
    assert stats["response_deviation_from_nominal"] == pytest.approx(from_nominal, rel=0.01)
    camera = radiometry.camera
    assert abs(camera.black_level_dn - 64.0) < 0.1  # the preset's dark level
    assert 0.8 < camera.noise_dn < 1.1  # read noise 2.4 e- at 0.38 DN/e-
    assert camera.max_deviation < 0.002 and camera.linear_limit_dn > 3000
    exposures = radiometry.metadata["response_exposures_us"]
    assert exposures["1"] > 100 * exposures["255"]  # bracketed


def test_the_emission_map_is_the_panels_fixed_pattern_within_one_percent(calibrated, measured):
    bench = calibrated[0]
    emission = measured.radiometry.emission
    assert (emission.x0, emission.y0, emission.shape) == (840, 440, (160, 200))
    y, x = np.mgrid[440:600, 840:1040]
    xy = np.column_stack([x.ravel(), y.ravel()]).astype(float)
    true = truth.emission(bench, xy)
    error = np.sqrt(np.mean((emission.at(xy) - true) ** 2))
    stats = measured.radiometry.statistics["emission"]
    print(f"seed {SEED}: emission error {100 * error:.2f} % RMS, truth {100 * true.std():.2f} %")
    assert error <= 0.01 and error < 0.3 * true.std()
    assert abs(stats["emission_rms"] - true.std()) < 0.005
    assert stats["patterns"] == stats["pitch_px"] ** 2 <= 225 and stats["unmeasured_pixels"] == 0
    assert np.all(emission.sigma < 0.01)
    # a lone pixel follows the curve the flat patch measured
    assert stats["sparse_response"]["max_deviation"] < 0.01


def test_the_file_keeps_the_bench_it_was_measured_on(calibrated, measured, tmp_path):
    bench = calibrated[0]
    path = save_radiometry(tmp_path / "radiometry.json", measured.radiometry)
    again = load_radiometry(path)
    metadata = again.metadata
    assert metadata["seed"] == SEED and metadata["camera"] == bench.camera.name
    assert metadata["display_size"] == [1920, 1200] and metadata["brightness"] == 1.0
    assert metadata["calibration_sha256"] == "0" * 64 and measured.warnings == []
    assert np.array_equal(again.emission.values, measured.radiometry.emission.values)
    assert again.response.dn_for(0.5) == measured.radiometry.response.dn_for(0.5)


def test_a_cancel_stops_the_measurements_and_puts_the_camera_back(calibrated):
    bench, calibration = calibrated
    exposure, cancel, seen = bench.camera.exposure_us, threading.Event(), []

    def progress(done, total, step):
        seen.append((done, total, step))
        if done == 2:
            cancel.set()

    with pytest.raises(OperationCancelledError, match="after 2 of 13 steps"):
        measure_response(bench, calibration, FAST, progress, cancel)
    assert seen[0] == (1, 13, "reference exposure") and seen[1][2].startswith("linearity")
    assert bench.camera.exposure_us == exposure
    with pytest.raises(OperationCancelledError, match="cancelled"):
        measure_emission(bench, calibration, EmissionSettings(region=REGION), cancel=cancel)
