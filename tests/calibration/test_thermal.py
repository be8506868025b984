"""Calibration sensitivity to temperature on a simulated bench with a daily thermal cycle."""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import sim_clock, truth
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.compensation.thermal import fit_drift, monitor_drift
from retina_gui.core.errors import RetinaError

from .synthetic import drifting_sim_profile

pytestmark = pytest.mark.slow

HOUR_S = 3600.0


@pytest.fixture
def drifting_bench(tmp_path):
    bench = load_bench(str(drifting_sim_profile(tmp_path)), seed=8)
    yield bench
    bench.close()


def test_offset_follows_the_temperature_while_the_spread_stays(drifting_bench):
    bench = drifting_bench
    calibration = calibrate_bench(bench, profile="sim-drift").calibration
    clock = sim_clock(bench)
    # 13 samples over a day: each sample is one frame and carries that frame's LoS jitter
    samples = monitor_drift(
        bench, calibration, samples=13, interval_s=2 * HOUR_S, wait=clock.advance, n_points=200
    )
    temperatures = [s.temperature_c for s in samples]
    assert np.ptp(temperatures) > 1.0  # the cycle moved the bench by more than a degree
    fit = fit_drift(samples, calibration.metadata["temperature_c"])
    true_slope = np.asarray(truth.hidden_errors(bench)["thermal_arcsec_per_c"])
    print(
        f"drift slope {fit.slope_arcsec_per_c} arcsec/C (truth {true_slope}), "
        f"offsets {[np.round(s.mean_arcsec, 2) for s in samples]}"
    )
    # the twin's drift is a LoS shift in camera axes (up to the camera's small roll), measured
    # through one frame's LoS jitter per sample: within 3 sigma of the slope that jitter allows
    # (0.6 arcsec a frame over 13 samples of a +-1.5 C day: sigma 0.16 arcsec/C)
    jitter = truth.hidden_errors(bench)["jitter_arcsec"]
    slope_sigma = jitter / (np.std(temperatures) * np.sqrt(len(samples)))
    assert np.all(np.abs(fit.slope_arcsec_per_c - true_slope) < 3.0 * slope_sigma)
    assert slope_sigma < 0.2
    # the offset at the calibration's temperature is the LoS jitter of the calibration's frames and
    # of the samples (one frame each): within 3 sigma of that, per axis
    captures = calibration.metadata["patterns"]
    sigma = jitter * np.sqrt(1.0 / captures + 1.0 / len(samples))
    assert np.all(np.abs(fit.offset_at_calibration_arcsec) < 3.0 * sigma)
    spreads = np.array([np.linalg.norm(s.std_arcsec) for s in samples])
    assert spreads.max() < 1.5 * spreads.min()  # the precision is constant (paper section 5.4)


def test_drift_fit_refuses_a_steady_temperature():
    from retina_gui.core.compensation.thermal import DriftSample

    steady = [DriftSample(t, 22.0, np.zeros(2), np.ones(2), 10) for t in (0.0, 1.0, 2.0)]
    with pytest.raises(RetinaError, match="did not change"):
        fit_drift(steady, 22.0)
