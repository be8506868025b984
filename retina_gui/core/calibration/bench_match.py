"""Whether a calibration belongs to the bench it is used on (ARCHITECTURE "Trust").

A calibration records the bench it was taken on (`bench_metadata`). On a camera or display of
another resolution it cannot be used at all; on another camera or display by name it is refused
unless the user allows another bench (`allow_other_bench`: cross-bench validation needs such
runs); another simulated seed, another profile or stages moved since are warned about loudly.
"""

from __future__ import annotations

import time

from hardware.base import Bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.errors import RetinaError

STAGE_TOLERANCE_MM = 0.05  # a stage moved further than this since the calibration is warned about
OVERRIDE = "allow_other_bench"


class OtherBenchError(RetinaError):
    """A calibration used on a bench with another camera or display."""


def bench_seed(bench: Bench) -> int | None:
    """The seed a simulated bench's hidden errors were drawn from (None for real hardware)."""
    return bench.settings.get("seed") if bench.settings.get("simulated") else None


def bench_metadata(bench: Bench, profile: str) -> dict:
    """What the calibration file records about the bench it was taken on."""
    return {
        "bench": profile,
        "bench_name": bench.name,
        "seed": bench_seed(bench),
        "simulated": bool(bench.settings.get("simulated", False)),
        "camera": bench.camera.name,
        "camera_size": [bench.camera.width, bench.camera.height],
        "camera_preset": bench.optics.camera_preset,
        "display": bench.display.name,
        "display_size": [bench.display.width, bench.display.height],
        "stage_positions_mm": {name: stage.position_mm for name, stage in bench.stages.items()},
        "temperature_c": bench.probe.read().celsius,
        "exposure_us": bench.camera.exposure_us,
        "gain_db": bench.camera.gain_db,
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def size_differences(calibration: Calibration, bench: Bench) -> list[str]:
    """Camera or display resolutions that differ from the calibration's: it cannot be used."""
    sizes = {
        "camera": ((calibration.camera.width, calibration.camera.height), bench.camera),
        "display": ((calibration.screen.width, calibration.screen.height), bench.display),
    }
    return [
        f"{key} {size[0]}x{size[1]} then, {device.width}x{device.height} now"
        for key, (size, device) in sizes.items()
        if tuple(size) != (device.width, device.height)
    ]


def device_differences(calibration: Calibration, bench: Bench) -> list[str]:
    """How the bench's camera and display differ by name from those the calibration records."""
    metadata = calibration.metadata
    return [
        f"{key} {metadata[key]!r} then, {device.name!r} now"
        for key, device in (("camera", bench.camera), ("display", bench.display))
        if key in metadata and metadata[key] != device.name
    ]


def bench_differences(
    calibration: Calibration, bench: Bench, read_stages: bool = True
) -> list[str]:
    """How the bench differs otherwise: the simulated seed, the profile and, when `read_stages`
    (a device query on real stages), the stage positions."""
    metadata, found = calibration.metadata, []
    if metadata.get("simulated") and metadata.get("seed") != bench_seed(bench):
        found.append(f"simulated bench seed {metadata.get('seed')} then, {bench_seed(bench)} now")
    if "bench_name" in metadata and metadata["bench_name"] != bench.name:
        found.append(f"bench {metadata['bench_name']!r} then, {bench.name!r} now")
    recorded = metadata.get("stage_positions_mm", {}) if read_stages else {}
    for name, stage in bench.stages.items():
        then = recorded.get(name) if isinstance(recorded, dict) else None
        if isinstance(then, int | float) and abs(stage.position_mm - then) > STAGE_TOLERANCE_MM:
            found.append(f"{name} stage at {then:.2f} mm then, {stage.position_mm:.2f} mm now")
    return found


def check_calibration_bench(
    calibration: Calibration,
    bench: Bench,
    allow_other_bench: bool = False,
    read_stages: bool = True,
) -> list[str]:
    """Refuse a calibration of another camera or display (OtherBenchError) unless allowed, and
    always one of another resolution; return the warnings to show loudly (another camera or
    display allowed, another simulated seed, profile or, with `read_stages`, stage positions)."""
    sizes = size_differences(calibration, bench)
    if sizes:
        raise OtherBenchError(
            "the calibration cannot be used on this bench (" + "; ".join(sizes) + "): calibrate "
            "this bench or load its calibration"
        )
    devices = device_differences(calibration, bench)
    if devices and not allow_other_bench:
        raise OtherBenchError(
            "the calibration was made on another bench (" + "; ".join(devices) + "): calibrate "
            "this bench or load its calibration (to use it anyway: --allow-other-bench, or "
            "'Allow another camera or display' in the panel)"
        )
    others = devices + bench_differences(calibration, bench, read_stages)
    if not others:
        return []
    return [
        "the calibration was taken on another bench (" + "; ".join(others) + "): its "
        "compensation may not fit this one; calibrate this bench or load its calibration"
    ]
