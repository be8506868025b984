"""Auto-exposure: iterate the exposure until a chosen percentile of the frame hits a target level.

The sensor response is linear in exposure, so each step scales the exposure by target / measured
level; a saturated frame carries no level, so the exposure is cut by a fixed factor instead. Steps
are clamped to [1/SATURATED_CUT, MAX_STEP] and to the camera's exposure range.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardware.base import Camera, Frame
from retina_gui.core.errors import RetinaError

SATURATED_LEVEL = 0.98  # of full scale: a pixel this bright is clipped (full well or ADC)
SATURATED_CUT = 4.0
MAX_STEP = 16.0


@dataclass(frozen=True)
class AutoExposureResult:
    exposure_us: float
    level: float  # the percentile's value as a fraction of full scale, at exposure_us
    iterations: int
    converged: bool
    frame: Frame
    reason: str


def saturation_dn(bit_depth: int) -> float:
    """The level from which a pixel counts as saturated: the full well often clips below the ADC's
    full scale."""
    return SATURATED_LEVEL * ((1 << bit_depth) - 1)


def percentile_level(frame: Frame, percentile: float) -> float:
    """The `percentile` of the frame's pixels as a fraction of full scale."""
    full_scale = float((1 << frame.bit_depth) - 1)
    return float(np.percentile(frame.data, percentile)) / full_scale


def auto_expose(
    camera: Camera,
    target_level: float = 0.7,
    percentile: float = 99.9,
    tolerance: float = 0.05,
    max_iterations: int = 10,
    progress: Callable[[float, str], None] | None = None,
) -> AutoExposureResult:
    """Set the camera's exposure so the `percentile` pixel sits at `target_level` of full scale.

    Converged when the level is within `tolerance` (relative) of the target. Stops early, not
    converged, when the exposure range is exhausted; the reason says which end.
    """
    if not 0.0 < target_level < SATURATED_LEVEL:
        raise RetinaError(
            f"auto-exposure target must be in (0, {SATURATED_LEVEL}) of full scale, got "
            f"{target_level}"
        )
    if not 0.0 < percentile <= 100.0:
        raise RetinaError(f"auto-exposure percentile must be in (0, 100], got {percentile}")
    low, high = camera.exposure_range_us
    exposure = float(camera.exposure_us)
    for iteration in range(1, max_iterations + 1):
        frame, frame_exposure = camera.grab(), exposure
        level = percentile_level(frame, percentile)
        if progress is not None:
            progress(iteration / max_iterations, f"{exposure:.0f} µs: level {level:.2f}")
        if abs(level - target_level) <= tolerance * target_level:
            return AutoExposureResult(exposure, level, iteration, True, frame, "on target")
        if level >= SATURATED_LEVEL:
            step = 1.0 / SATURATED_CUT
        else:
            step = min(target_level / max(level, 1e-6), MAX_STEP)
        wanted = float(np.clip(exposure * step, low, high))
        if wanted == exposure:
            end = "shortest" if step < 1 else "longest"
            reason = f"the {end} exposure ({exposure:.0f} µs) gives level {level:.2f}"
            advice = "; lower the gain or the display level" if step < 1 else "; raise the gain"
            return AutoExposureResult(exposure, level, iteration, False, frame, reason + advice)
        camera.set_exposure(wanted)
        exposure = float(camera.exposure_us)
    return AutoExposureResult(
        frame_exposure,
        level,
        max_iterations,
        False,
        frame,
        f"not settled in {max_iterations} frames",
    )
