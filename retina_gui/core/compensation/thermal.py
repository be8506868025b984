"""Sensitivity of a calibration to temperature (paper section 5.4).

A calibration is kept fixed; at regular intervals never-seen patterns are shown with upstream
compensation and the mean and spread of the LoS error are recorded with the probe temperature.
The offset follows the temperature (thermo-elastic tilts) while the spread stays constant.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench, OperationCancelledError
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.validation import validate_bench
from retina_gui.core.errors import RetinaError


@dataclass(frozen=True)
class DriftSample:
    """Mean and standard deviation of the LoS error (x, y in camera axes, arcsec) at one time."""

    time_s: float
    temperature_c: float
    mean_arcsec: NDArray[np.float64]  # (2,)
    std_arcsec: NDArray[np.float64]  # (2,)
    points: int


@dataclass(frozen=True)
class DriftFit:
    """Linear fit of the offset against temperature and the derivative correlation."""

    slope_arcsec_per_c: NDArray[np.float64]  # (2,)
    offset_at_calibration_arcsec: NDArray[np.float64]  # (2,) at the calibration temperature
    # of |dT/dt| with |d offset/dt| (paper fig. temp_shift_derivative); 0 where a rate is constant
    derivative_correlation: float


def monitor_drift(
    bench: Bench,
    calibration: Calibration,
    samples: int,
    interval_s: float,
    wait: Callable[[float], None] | None = None,
    mode: str = "subpixel",
    n_points: int = 300,
    progress: Callable[[int, int], None] | None = None,
    cancel: threading.Event | None = None,
    allow_other_bench: bool = False,
    on_sample: Callable[[list[DriftSample]], None] | None = None,
    previous: Sequence[DriftSample] = (),
) -> list[DriftSample]:
    """Validate `samples` times, `interval_s` apart (`wait`, by default bench_wait: simulated
    time on the twin, real time on hardware); a calibration of another bench is refused before
    the first sample unless allowed.
    `on_sample(samples so far)` hears of each sample as it is taken (to keep them on disk).

    `previous` resumes a stopped run of the same settings: its samples count towards `samples`,
    and the next one is taken one interval after the last of them on the probe's clock (at once
    when that time has passed)."""
    if samples < 2 or interval_s <= 0:
        raise RetinaError(f"need >= 2 samples and a positive interval, got {samples}, {interval_s}")
    if len(previous) > samples:
        raise RetinaError(f"{len(previous)} samples were taken already, more than {samples}")
    check_calibration_bench(calibration, bench, allow_other_bench)
    wait = bench_wait(bench, cancel) if wait is None else wait
    ifov = float(calibration.statistics.get("camera_ifov_arcsec", 0.0))
    result = list(previous)
    for index in range(len(previous), samples):
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError(f"drift monitoring cancelled after {index} samples")
        if index and index == len(previous):
            wait(max(0.0, result[-1].time_s + interval_s - bench.probe.read().timestamp))
        elif index:
            wait(interval_s)
        reading = bench.probe.read()
        run = validate_bench(
            bench, calibration, mode, n_points, allow_other_bench=allow_other_bench
        )
        camera_ifov = ifov or run.statistics["camera_ifov_arcsec"]
        error = run.error_px * camera_ifov
        result.append(
            DriftSample(
                reading.timestamp,
                reading.celsius,
                error.mean(axis=0),
                error.std(axis=0),
                len(error),
            )
        )
        if on_sample is not None:
            on_sample(result)
        if progress is not None:
            progress(index + 1, samples)
    return result


def bench_wait(bench: Bench, cancel: threading.Event | None = None) -> Callable[[float], None]:
    """How a drift run waits on `bench`: Bench.wait (a simulated bench lets its simulated time
    pass, real hardware waits in real time), ended by `cancel` with OperationCancelledError."""

    def wait(seconds: float) -> None:
        try:
            bench.wait(seconds, cancel)
        except OperationCancelledError:
            raise OperationCancelledError(
                "drift monitoring cancelled while waiting for a sample"
            ) from None

    return wait


def fit_drift(samples: list[DriftSample], calibration_temperature_c: float) -> DriftFit:
    """Offset = slope (T - T_cal) + offset0 by least squares, and the derivative correlation."""
    if len(samples) < 3:
        raise RetinaError("a drift fit needs at least 3 samples")
    temperature = np.array([s.temperature_c for s in samples])
    offset = np.array([s.mean_arcsec for s in samples])
    times = np.array([s.time_s for s in samples])
    if np.ptp(temperature) == 0:
        raise RetinaError(
            "the temperature did not change during the monitoring: nothing to fit; monitor "
            "longer, across a change of temperature"
        )
    design = np.column_stack([temperature - calibration_temperature_c, np.ones_like(temperature)])
    (slope, offset0), *_ = np.linalg.lstsq(design, offset, rcond=None)
    rate_t = np.abs(np.diff(temperature) / np.diff(times))
    rate_offset = np.linalg.norm(np.diff(offset, axis=0), axis=1) / np.diff(times)
    with np.errstate(invalid="ignore", divide="ignore"):  # a constant rate: no correlation
        correlation = float(np.corrcoef(rate_t, rate_offset)[0, 1]) if len(rate_t) > 1 else 0.0
    return DriftFit(slope, offset0, correlation if np.isfinite(correlation) else 0.0)
