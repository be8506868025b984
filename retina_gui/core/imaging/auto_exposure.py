"""Auto-exposure: iterate the exposure until a percentile level reaches a target of full scale.

Three criteria measure the level: a percentile of the frame's pixels (`"frame"`, for extended
scenes), a percentile of the detected spots' peaks above the background (`"spots"`, for sparse
dot patterns, whose few lit pixels a frame percentile would miss), or the higher of both
(`"auto"`, the live view's, for whatever the display shows). The
sensor response is linear in exposure, so each step scales the exposure by target / measured level;
a saturated frame carries no level, so the exposure is cut by a fixed factor instead (or half
way, geometrically, to the longest unsaturated one seen), and the steps after it stay below it:
a scene whose brightest spots clip before the percentile reaches the target settles just below
saturation instead of swinging across it. Steps are clamped to [1/SATURATED_CUT, MAX_STEP] and
to the camera's exposure range.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hardware.base import Camera, Frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.centroids import detect_spots

SATURATED_LEVEL = 0.98  # of full scale: a pixel this bright is clipped (full well or ADC)
SATURATED_CUT = 4.0
MAX_STEP = 16.0
Criterion = Literal["frame", "spots", "auto"]
DEFAULT_PERCENTILE = {"frame": 99.9, "spots": 95.0, "auto": 99.9}


@dataclass(frozen=True)
class AutoExposureResult:
    exposure_us: float
    level: float  # the criterion's level as a fraction of full scale, at exposure_us
    iterations: int
    converged: bool
    frame: Frame
    reason: str


def full_scale_dn(bit_depth: int) -> float:
    """The largest value of a `bit_depth`-bit pixel."""
    return float((1 << bit_depth) - 1)


def saturation_dn(bit_depth: int) -> float:
    """The level from which a pixel counts as saturated: the full well often clips below the ADC's
    full scale."""
    return SATURATED_LEVEL * full_scale_dn(bit_depth)


def percentile_level(frame: Frame, percentile: float) -> float:
    """The `percentile` of the frame's pixels as a fraction of full scale."""
    return float(np.percentile(frame.data, percentile)) / full_scale_dn(frame.bit_depth)


def spot_peak_level(
    frame: Frame, percentile: float, saturated_share: float = 0.0
) -> tuple[float, bool]:
    """The `percentile` of the spots' peaks above the background, as a fraction of full scale,
    and whether more than `saturated_share` of the spots reach saturation_dn; RetinaError naming
    the likely cause when no spot shows."""
    spots = detect_spots(frame.data)
    if len(spots) == 0:
        blended = int(np.sum(spots.rejected_reason == "merged"))
        if blended:
            raise RetinaError(
                f"no isolated spot in the camera frame, {blended} blended ones: the bench "
                "looks out of focus (check the stage positions) or the dots are too close "
                "(raise PatternSettings.min_spacing_camera_px)"
            )
        raise RetinaError(
            "no spot is visible in the camera: check that the display is on, the pattern is "
            "in the camera's field of view and the camera is not capped"
        )
    peak = float(np.percentile(spots.peak_dn, percentile)) - spots.background_dn
    clipped = np.count_nonzero(spots.peak_dn >= saturation_dn(frame.bit_depth))
    saturated = bool(clipped > saturated_share * len(spots))
    return peak / full_scale_dn(frame.bit_depth), saturated


def measure_level(
    frame: Frame, criterion: Criterion, percentile: float, saturated_share: float = 0.0
) -> tuple[float, bool]:
    """The frame's level under `criterion` (fraction of full scale) and whether it saturates
    (for spots: more than `saturated_share` of them).

    "auto" (the live view's: any scene) takes the higher of the frame's `percentile` and the
    spots' peaks (their default percentile) when the frame has spots, so a sparse dot pattern,
    whose lit pixels the frame percentile misses, is not driven into saturation."""
    if criterion == "spots":
        return spot_peak_level(frame, percentile, saturated_share)
    level = percentile_level(frame, percentile)
    saturated = level >= SATURATED_LEVEL
    if criterion == "auto":
        try:
            peaks, peaks_saturated = spot_peak_level(frame, DEFAULT_PERCENTILE["spots"])
        except RetinaError:  # no isolated spot: an extended scene, or nothing lit
            return level, saturated
        return max(level, peaks), saturated or peaks_saturated
    return level, saturated


def auto_expose(
    camera: Camera,
    target_level: float = 0.7,
    percentile: float | None = None,
    tolerance: float = 0.05,
    max_iterations: int = 10,
    progress: Callable[[float, str], None] | None = None,
    criterion: Criterion = "frame",
    grab: Callable[[], Frame] | None = None,
    saturated_share: float = 0.0,
) -> AutoExposureResult:
    """Set the camera's exposure so the criterion's `percentile` sits at `target_level` of full
    scale (percentile defaults: 99.9 of the frame, 95 of the spot peaks).

    Converged when the level is within `tolerance` (relative) of the target and nothing saturates
    (the "spots" criterion: no more than `saturated_share` of the spots, e.g. a star field's
    brightest, which a camera exposed for the faint ones clips as a star tracker does).
    Stops early, not converged, when the exposure range is exhausted; the reason says which end.
    `grab` takes each frame (default `camera.grab`; e.g. show a pattern first). The camera is left
    at the returned exposure, the one of the returned frame.
    """
    if criterion not in DEFAULT_PERCENTILE:
        raise RetinaError(
            f"auto-exposure criterion must be 'frame', 'spots' or 'auto', got {criterion!r}"
        )
    percentile = DEFAULT_PERCENTILE[criterion] if percentile is None else percentile
    if not 0.0 < target_level < SATURATED_LEVEL:
        raise RetinaError(
            f"auto-exposure target must be in (0, {SATURATED_LEVEL}) of full scale, got "
            f"{target_level}"
        )
    if not 0.0 < percentile <= 100.0:
        raise RetinaError(f"auto-exposure percentile must be in (0, 100], got {percentile}")
    if max_iterations < 1:
        raise RetinaError(f"auto-exposure needs max_iterations >= 1, got {max_iterations}")
    grab = camera.grab if grab is None else grab
    low, high = camera.exposure_range_us
    exposure = float(camera.exposure_us)
    floor, ceiling = 0.0, np.inf  # the longest exposure seen unsaturated, the shortest saturated
    for iteration in range(1, max_iterations + 1):
        frame = grab()
        level, saturated = measure_level(frame, criterion, percentile, saturated_share)
        if progress is not None:
            progress(iteration / max_iterations, f"{exposure:.0f} µs: level {level:.2f}")
        if not saturated and abs(level - target_level) <= tolerance * target_level:
            return AutoExposureResult(exposure, level, iteration, True, frame, "on target")
        if saturated:
            ceiling = min(ceiling, exposure)
        else:
            floor = max(floor, exposure)
        if not saturated and level < target_level and ceiling <= exposure * (1 + tolerance):
            reason = "just below saturation: the brightest clip before the level reaches target"
            return AutoExposureResult(exposure, level, iteration, True, frame, reason)
        if saturated:  # bisect (geometrically) towards the longest unsaturated exposure
            step = np.sqrt(floor / exposure) if floor > 0 else 1.0 / SATURATED_CUT
        else:  # linear response, below the shortest saturating exposure: half way at most
            step = min(target_level / max(level, 1e-6), MAX_STEP, np.sqrt(ceiling / exposure))
        wanted = float(np.clip(exposure * step, low, high))
        if wanted == exposure:
            end = "shortest" if step < 1 else "longest"
            reason = f"the {end} exposure ({exposure:.0f} µs) gives level {level:.2f}"
            advice = "; lower the gain or the display level" if step < 1 else "; raise the gain"
            return AutoExposureResult(exposure, level, iteration, False, frame, reason + advice)
        if iteration == max_iterations:
            break
        camera.set_exposure(wanted)
        exposure = float(camera.exposure_us)
    return AutoExposureResult(
        exposure, level, max_iterations, False, frame, f"not settled in {max_iterations} frames"
    )
