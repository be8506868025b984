"""The radiometric characterisation of a calibrated bench, headless: the display response and
camera linearity, then the emission map, gathered into a Radiometry with the bench's identity.
`retina radiometry` drives it."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from hardware.base import Bench
from retina_gui.core.calibration.acquisition import Progress
from retina_gui.core.calibration.bench_match import bench_metadata, check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.imaging.radiometry import nominal_curve
from retina_gui.core.radiometry.measure_emission import EmissionSettings, measure_emission
from retina_gui.core.radiometry.measure_response import ResponseSettings, measure_response
from retina_gui.core.radiometry.radiometric_file import Radiometry


@dataclass(frozen=True)
class RadiometryRun:
    """A measured Radiometry and the warnings about the calibration's bench."""

    radiometry: Radiometry
    warnings: list[str] = field(default_factory=list)


def measure_radiometry(
    bench: Bench,
    calibration: Calibration,
    profile: str,
    emission: bool = True,
    response_settings: ResponseSettings | None = None,
    emission_settings: EmissionSettings | None = None,
    calibration_sha256: str | None = None,
    allow_other_bench: bool = False,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> RadiometryRun:
    """Measure the bench's radiometry through its calibration (refused for another bench's
    unless `allow_other_bench`); `progress` hears each stage's steps, named by the stage."""
    warnings = check_calibration_bench(calibration, bench, allow_other_bench)
    started = time.monotonic()
    metadata = {
        **bench_metadata(bench, profile),
        "brightness": bench.display.brightness,
        "calibration_sha256": calibration_sha256,
    }

    def stage(name: str) -> Progress | None:
        if progress is None:
            return None
        return lambda done, total, step: progress(done, total, f"{name}: {step}")

    response = measure_response(bench, calibration, response_settings, stage("response"), cancel)
    mapped = None
    if emission:
        mapped = measure_emission(
            bench, calibration, emission_settings, stage("emission"), cancel, response.response
        )
    nominal = nominal_curve(bench.display)
    statistics = {
        "response_deviation_from_nominal": response.response.deviation_from(nominal),
        "nominal_gamma": nominal.gamma,
        "response": response.statistics,
        "camera": response.camera.to_dict(),
        "seconds": round(time.monotonic() - started, 2),
    }
    metadata["response_exposures_us"] = {str(k): v for k, v in response.exposures_us.items()}
    if mapped is not None:
        statistics["emission"] = mapped.statistics
        metadata["emission_exposure_us"] = mapped.exposure_us
    emission_map = mapped.emission if mapped is not None else None
    radiometry = Radiometry(response.response, response.camera, emission_map, metadata, statistics)
    return RadiometryRun(radiometry, warnings)
