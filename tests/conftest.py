"""Fixtures shared across the test packages."""

import os

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


@pytest.fixture(scope="session")
def seed1_calibration():
    """One calibration of the seed-1 sim bench, shared by the tests that need a calibrated bench
    (each still opens a fresh seed-1 bench, the same bench)."""
    from hardware.profile import load_bench
    from retina_gui.core.calibration.pipeline import calibrate_bench

    bench = load_bench("sim", seed=1)
    try:
        return calibrate_bench(bench, "sim").calibration
    finally:
        bench.close()
