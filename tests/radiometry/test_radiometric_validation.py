"""Radiometric validation on the seed-1 twin, graded on the acquired images: never-seen point
sources and flat patches at 0.01-0.8 of full radiance shown through the measured response and
emission map come out within 1 % RMS of their requested fluxes, through the nominal gamma 3 %
or more off (the panel's 3 % fixed pattern and its true gamma)."""

import threading

import numpy as np
import pytest

from hardware.base import OperationCancelledError
from hardware.sim import truth
from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.compensation.radiometric_validation import (
    RadiometricSettings,
    validate_radiometry,
)

from .conftest import REGION

# inside the map the package's fixture measured: 3 bands of one 26 px-spaced pattern each, 20
# patches of 20 px
QUICK = RadiometricSettings(
    bands=3,
    spacing_px=26.0,
    cell_px=36,
    patch_px=20,
    margin_px=5.0,
    grabs=1,
    dark_frames=1,
    region=ScreenRegion(REGION.x0 + 8, REGION.y0 + 8, REGION.x1 - 8, REGION.y1 - 8),
)


@pytest.fixture(scope="module")
def validated(calibrated, measured):
    bench, calibration = calibrated
    exposure, shown = bench.camera.exposure_us, bench.display.current_frame().copy()
    seen = []
    run = validate_radiometry(
        bench,
        calibration,
        measured.radiometry,
        n_points=75,
        settings=QUICK,
        progress=lambda done, total, step: seen.append((done, total, step)),
    )
    assert bench.camera.exposure_us == exposure  # put back, and the display
    assert np.array_equal(bench.display.current_frame(), shown)
    return run, seen


def test_fluxes_through_the_measured_radiometry_are_within_one_percent(validated):
    run, seen = validated
    stats = run.statistics
    for curve in ("nominal", "measured"):
        for kind in ("points", "flats"):
            figures = stats[curve][kind]
            print(
                f"{curve} {kind} ({figures['count']}): {figures['rms_percent']:.2f} % RMS, "
                f"p99 {figures['p99_percent']:.2f} %"
            )
    assert stats["measured"]["points"]["count"] >= 50 and stats["measured"]["flats"]["count"] == 60
    assert stats["measured"]["points"]["rms_percent"] <= 1.0
    assert stats["measured"]["flats"]["rms_percent"] <= 1.0
    assert stats["nominal"]["points"]["rms_percent"] >= 2.5  # the nominal gamma: 2.9 % off
    assert stats["nominal"]["flats"]["rms_percent"] >= 2.0
    assert run.warnings == []
    assert seen[-1][0] == seen[-1][1] == len(seen) and "measured curve" in seen[-1][2]


def test_the_nominal_errors_follow_the_panels_true_gamma(calibrated, validated):
    """The flats' nominal error is the true gamma's departure: a patch at level L through the
    nominal gamma shows L^(gamma_true / 2.2), so its ratio to L falls with L by that power."""
    bench = calibrated[0]
    run = validated[0]
    level = run.requested["flats"]
    error = run.errors["nominal"]["flats"]
    gamma = truth.hidden_errors(bench)["display_gamma"]
    slope = np.polyfit(np.log(level), np.log1p(error), 1)[0]
    assert slope == pytest.approx(gamma / 2.2 - 1, abs=0.005)
    flat = np.polyfit(np.log(level), np.log1p(run.errors["measured"]["flats"]), 1)[0]
    assert abs(flat) < 0.002


def test_a_cancel_stops_the_validation_and_puts_the_bench_back(calibrated, measured):
    bench, calibration = calibrated
    exposure, cancel = bench.camera.exposure_us, threading.Event()
    cancel.set()
    with pytest.raises(OperationCancelledError, match="cancelled after 0 of the frames"):
        validate_radiometry(
            bench, calibration, measured.radiometry, 75, settings=QUICK, cancel=cancel
        )
    assert bench.camera.exposure_us == exposure
