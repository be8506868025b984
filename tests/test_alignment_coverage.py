"""The alignment's sensor coverage on the live image (a full-screen frame against a dark one),
graded with the twin's truth: the budget twin's screen lights the whole sensor, the default
exact-fill twin's leaves the rows its decentred screen does not reach."""

from contextlib import closing

import numpy as np
import pytest
from exact_fill import exact_fill_profile, uncentred_profile

from hardware.coverage import covered_fraction, sensor_grid
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.alignment import lit_fraction, measure_sensor_coverage
from retina_gui.core.errors import RetinaError


def true_coverage(bench) -> float:
    camera, display = bench.camera, bench.display
    seen = truth.camera_to_screen(bench, sensor_grid(camera.width, camera.height, step=4))
    return covered_fraction(seen, (display.width, display.height))


@pytest.mark.parametrize(("exact", "seed"), [(False, 1), (True, 2)])
def test_the_share_of_the_sensor_the_screen_lights_is_the_truth(tmp_path, exact, seed):
    profile = str((exact_fill_profile if exact else uncentred_profile)(tmp_path))
    with closing(load_bench(profile, seed=seed)) as bench:
        before = bench.camera.exposure_us
        measured = measure_sensor_coverage(bench)
        assert bench.camera.exposure_us == before
        expected = true_coverage(bench)
    assert measured == pytest.approx(expected, abs=2e-3)
    if exact:
        assert expected < 0.9  # seed 2's screen misses about 14 % of the sensor
    else:
        assert measured == expected == 1.0


def test_a_dark_screen_is_refused_with_the_checks_to_make():
    dark = np.full((8, 8), 64.0)
    with pytest.raises(RetinaError, match="no brighter than the dark one"):
        lit_fraction(dark, dark)
    lit = dark.copy()
    lit[:, :6] += 1000.0
    assert lit_fraction(lit, dark) == 0.75
