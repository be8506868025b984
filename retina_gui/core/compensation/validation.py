"""Compensation validation on never-seen point patterns (paper sections 5.2-5.3).

Targets at sub-pixel screen positions (intended LoS l = K_s^-1 p) are compensated upstream
(pixelic: the nearest pixel of q = K_s D^-1(l); subpixel: the three-pixel split at q; none: the
target's own nearest pixel) or shown as they are and corrected downstream (downstream: the
three-pixel split at p, centroids through D^-1), displayed and acquired. The error is measured
on the acquired images: centroid -> camera LoS -> angle to the intended LoS, and the 2-D pixel
error through the ideal K_f.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench
from retina_gui.core.calibration.acquisition import (
    DisplayJob,
    Progress,
    acquire,
    session_exposure,
)
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import (
    DotPattern,
    pattern_frame,
    predicted_camera_px,
    validation_targets,
    visible_region,
)
from retina_gui.core.calibration.pipeline import (
    PATTERN_LEVEL,
    PatternSettings,
    calibration_dot_patterns,
    match_captures,
    screen_ifov_arcsec,
)
from retina_gui.core.calibration.projection import (
    camera_ifov_arcsec,
    camera_los,
    project_distorted,
)
from retina_gui.core.calibration.statistics import angular_error_arcsec, pixel_error, summary
from retina_gui.core.compensation.downstream import downstream_los
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.compensation.subpixel import render_point_sources
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import nominal_curve

MODES = ("pixelic", "subpixel", "downstream", "none")
MIN_POINTS = 50
MAX_POINTS = 100_000  # validation targets: about 60 display patterns


@dataclass(frozen=True)
class ValidationRun:
    """Per-point errors of a validation and their statistics."""

    mode: str
    targets_px: NDArray[np.float64]  # intended screen positions of the matched points
    error_arcsec: NDArray[np.float64]
    error_px: NDArray[np.float64]  # (N, 2): K_f l_camera - K_f l_intended
    statistics: dict
    warnings: list[str] = field(default_factory=list)  # the calibration's bench differs


def calibration_dots(calibration: Calibration) -> NDArray[np.float64]:
    """The calibration's own dots, rebuilt from the pattern settings in its metadata."""
    settings = calibration.metadata.get("pattern_settings")
    if not isinstance(settings, dict):
        return np.zeros((0, 2))
    try:
        patterns = PatternSettings(**settings)
    except TypeError as error:
        raise RetinaError(f"calibration metadata has bad pattern_settings ({error})") from None
    dot_sets = calibration_dot_patterns(calibration.screen, calibration.camera, patterns)
    return np.vstack([p.dots_px for p in dot_sets])


def validation_frame(
    bench: Bench, calibration: Calibration, targets_px: NDArray, mode: str
) -> tuple[NDArray, NDArray[np.bool_]]:
    """The display frame of one validation pattern and the mask of targets it shows."""
    screen = calibration.screen
    curve = nominal_curve(bench.display)
    if mode in ("subpixel", "downstream"):
        # downstream shows the scene as it is and corrects the centroids after acquisition
        shown = targets_px if mode == "downstream" else upstream_screen_px(calibration, targets_px)
        return render_point_sources(shown, PATTERN_LEVEL, screen.width, screen.height, curve)
    shown = targets_px if mode == "none" else upstream_screen_px(calibration, targets_px)
    pixels = np.rint(shown)
    drawn = np.all((pixels >= 0) & (pixels < [screen.width, screen.height]), axis=1)
    dtype = bench.display.current_frame().dtype
    level = int(curve.dn_for(PATTERN_LEVEL))
    return pattern_frame(pixels[drawn], screen.width, screen.height, level, dtype), drawn


def expected_camera_px(calibration: Calibration, targets_px: NDArray, mode: str) -> NDArray:
    """Where the targets should appear: at their intended LoS when compensated upstream, through
    the fitted D when shown as they are (downstream and none)."""
    screen, camera = calibration.screen, calibration.camera
    if mode in ("downstream", "none"):
        return project_distorted(calibration.model.forward(screen.los(targets_px)), camera)
    return predicted_camera_px(targets_px, screen, camera)


def validate_bench(
    bench: Bench,
    calibration: Calibration,
    mode: str = "subpixel",
    n_points: int = 2000,
    seed: int = 1,
    spacing_px: float = 36.0,
    session_dir: str | Path | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    save_frames: bool = False,
    allow_other_bench: bool = False,
) -> ValidationRun:
    """Display compensated never-seen targets, acquire them and measure the LoS errors.

    A calibration of another bench is refused unless `allow_other_bench`
    (bench_match.check_calibration_bench); its warnings are in the run's `warnings`.
    """
    if mode not in MODES:
        raise RetinaError(f"validation mode must be one of {MODES}, got {mode!r}")
    if n_points < MIN_POINTS:
        raise RetinaError(
            f"validation needs at least {MIN_POINTS} targets for robust association and "
            f"percentiles, got {n_points}"
        )
    warnings = check_calibration_bench(calibration, bench, allow_other_bench)
    screen, camera = calibration.screen, calibration.camera
    region = visible_region(screen, camera, margin_px=8.0)
    patterns = validation_targets(
        region, n_points, spacing_px, exclude_px=calibration_dots(calibration), seed=seed
    )
    jobs, shown_patterns, off_screen = [], [], 0
    for pattern in patterns:
        frame, drawn = validation_frame(bench, calibration, pattern.dots_px, mode)
        off_screen += int(np.sum(~drawn))  # compensated off the display: sensor coverage
        jobs.append(DisplayJob(f"{pattern.name}-{mode}", frame))
        shown_patterns.append(DotPattern(pattern.name, pattern.dots_px[drawn], pattern.ids[drawn]))
    exposure_us = session_exposure(bench, jobs[0].frame, session_dir)
    settings = {"mode": mode, "seed": seed, "exposure_us": exposure_us}
    captures = acquire(bench, jobs, session_dir, progress, cancel, save_frames, settings)
    matches = match_captures(
        shown_patterns,
        [capture.spots.xy_px for capture in captures],
        [expected_camera_px(calibration, p.dots_px, mode) for p in shown_patterns],
        (camera.width, camera.height),
    )
    intended = screen.los(matches.dots_px)
    if mode == "downstream":
        seen = downstream_los(calibration, matches.spots_px)
    else:
        seen = camera_los(matches.spots_px, camera)
    error_arcsec = angular_error_arcsec(intended, seen)
    error_px = pixel_error(intended, seen, camera)
    statistics = {
        "points": len(intended),
        "mode": mode,
        "error_arcsec": summary(error_arcsec),
        "error_px": summary(np.linalg.norm(error_px, axis=1)),
        "mean_error_px": error_px.mean(axis=0).tolist(),
        "camera_ifov_arcsec": camera_ifov_arcsec(camera),
        "screen_ifov_arcsec": screen_ifov_arcsec(screen, calibration.model),
        "unmatched_targets": matches.unmatched_dots,
        "outside_targets": matches.outside_dots,
        "off_screen_targets": off_screen,
        "unmatched_spots": matches.unmatched_spots,
    }
    return ValidationRun(mode, matches.dots_px, error_arcsec, error_px, statistics, warnings)
