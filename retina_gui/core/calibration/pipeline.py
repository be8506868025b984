"""The calibration procedure of paper section 5.2, headless: patterns -> acquisition ->
centroids -> association -> D, D^-1 -> statistics -> calibration file. The `retina calibrate`
command drives `calibrate_bench`; the GUI wizard drives its stages (plan_calibration, acquire,
match_plan, fit_calibration) one page at a time.
"""

from __future__ import annotations

import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench, CameraIntrinsics
from retina_gui.core.calibration.acquisition import (
    Capture,
    DisplayJob,
    Progress,
    acquire,
    session_exposure,
)
from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.bench_match import bench_metadata, bench_seed
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import (
    ErrorModel,
    Robust,
    check_degree,
    fit_error_model,
    fit_homography_model,
    select_degree,
)
from retina_gui.core.calibration.patterns import (
    DotPattern,
    calibration_patterns,
    pattern_frame,
    predicted_camera_px,
    split_for_spacing,
    visible_region,
)
from retina_gui.core.calibration.projection import (
    ScreenCamera,
    camera_ifov_arcsec,
    camera_los,
    screen_camera_for_bench,
)
from retina_gui.core.calibration.statistics import angular_error_arcsec, pixel_error, summary
from retina_gui.core.imaging.radiometry import nominal_curve

PATTERN_LEVEL = 1.0  # relative radiance of calibration dots (the display's full scale)


@dataclass(frozen=True)
class PatternSettings:
    """How the calibration dots are laid out: a dense grid of `step_px` screen pixels, split so
    that dots of one pattern stay `min_spacing_camera_px` apart in the camera (or `split` sub-grids
    per axis when given)."""

    step_px: float = 18.0
    min_spacing_camera_px: float = 27.0
    split: int | None = None
    copies: int = 1
    jitter_fraction: float = 0.2
    margin_px: float = 4.0
    seed: int = 0


@dataclass(frozen=True)
class Matches:
    """Associated dot/spot pairs of a set of captures, and what could not be matched: dots
    expected in the frame without a spot (screen px), dots predicted outside the frame, and
    spots matching no dot (camera px)."""

    dots_px: NDArray[np.float64]  # screen px of matched dots (or intended targets)
    spots_px: NDArray[np.float64]  # camera px of their spots
    unmatched_dots: int
    outside_dots: int
    unmatched_spots: int
    unmatched_dots_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    unmatched_spots_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass(frozen=True)
class CalibrationRun:
    """A calibration and the per-point data behind its statistics (for reports and the GUI)."""

    calibration: Calibration
    los_screen: NDArray[np.float64]
    los_camera: NDArray[np.float64]
    residual_arcsec: NDArray[np.float64]
    residual_px: NDArray[np.float64]  # (N, 2)
    held_out_rms_arcsec: dict[int, float] = field(default_factory=dict)


def match_captures(
    patterns: list[DotPattern],
    spots_per_pattern: list[NDArray[np.float64]],
    predicted_per_pattern: list[NDArray[np.float64]],
    frame_size: tuple[int, int],
) -> Matches:
    """Associate each pattern's predicted dots with its spots and pool the pairs."""
    dots, spots, lost_dots, stray_spots, outside = [], [], [], [], 0
    for pattern, found, predicted in zip(
        patterns, spots_per_pattern, predicted_per_pattern, strict=True
    ):
        result = associate(predicted, found, frame_size)
        dots.append(pattern.dots_px[result.dot_index])
        spots.append(found[result.spot_index])
        lost_dots.append(pattern.dots_px[result.unmatched_dots])
        stray_spots.append(found[result.unmatched_spots])
        outside += len(result.outside_dots)
    lost, stray = np.vstack(lost_dots), np.vstack(stray_spots)
    return Matches(np.vstack(dots), np.vstack(spots), len(lost), outside, len(stray), lost, stray)


def screen_ifov_arcsec(screen: ScreenCamera, model: ErrorModel) -> float:
    """One screen pixel at the screen centre as the camera sees it (through D), in arcsec."""
    centre = screen.centre_px
    probes = screen.los(np.array([centre, centre + [1, 0], centre + [0, 1]]))
    seen = model.forward(probes)
    steps = angular_error_arcsec(seen[[0, 0]], seen[[1, 2]])
    return float(steps.mean())


@dataclass(frozen=True)
class CalibrationPlan:
    """What a calibration shows: K_s, the camera intrinsics used, the dot patterns, their frames."""

    screen: ScreenCamera
    camera: CameraIntrinsics
    settings: PatternSettings
    patterns: list[DotPattern]
    jobs: list[DisplayJob]


def plan_calibration(
    bench: Bench,
    intrinsics: CameraIntrinsics | None = None,
    patterns: PatternSettings = PatternSettings(),
) -> CalibrationPlan:
    """The dot patterns over the screen region the camera sees, and their display frames.

    `intrinsics` overrides the camera's own (e.g. from an OpenCV calibration file).
    """
    camera = intrinsics or bench.camera.intrinsics
    screen = screen_camera_for_bench(bench)
    dot_patterns = calibration_dot_patterns(screen, camera, patterns)
    level = int(nominal_curve(bench.display).dn_for(PATTERN_LEVEL))
    dtype = bench.display.current_frame().dtype
    jobs = [
        DisplayJob(p.name, pattern_frame(p.dots_px, screen.width, screen.height, level, dtype))
        for p in dot_patterns
    ]
    return CalibrationPlan(screen, camera, patterns, dot_patterns, jobs)


def match_plan(plan: CalibrationPlan, captures: list[Capture]) -> Matches:
    """Associate every pattern of the plan with the spots of its capture."""
    camera = plan.camera
    return match_captures(
        plan.patterns,
        [capture.spots.xy_px for capture in captures],
        [predicted_camera_px(p.dots_px, plan.screen, camera) for p in plan.patterns],
        (camera.width, camera.height),
    )


def fit_calibration(
    plan: CalibrationPlan,
    matches: Matches,
    metadata: dict,
    degree: int | None = None,
    model_kind: str = "polynomial",
    robust: Robust = None,
    folds: int = 5,
) -> CalibrationRun:
    """Fit D and D^-1 on the matched dots; `degree` None selects it by k-fold held-out error."""
    screen, camera = plan.screen, plan.camera
    los_screen = screen.los(matches.dots_px)
    los_camera = camera_los(matches.spots_px, camera)
    held_out = {}
    if model_kind == "homography":
        model = fit_homography_model(los_screen, los_camera)
    else:
        if degree is None:
            degree, held_out = select_degree(los_screen, los_camera, folds=folds, robust=robust)
        model, _ = fit_error_model(los_screen, los_camera, degree, robust)
    estimated = model.inverse(los_camera)
    residual_arcsec = angular_error_arcsec(los_screen, estimated)
    residual_px = pixel_error(los_screen, estimated, camera)
    statistics = {
        "points": len(los_screen),
        "degree": int(model.degree),
        "model": model.kind,
        "residual_arcsec": summary(residual_arcsec),
        "residual_px": summary(np.linalg.norm(residual_px, axis=1)),
        "camera_ifov_arcsec": camera_ifov_arcsec(camera),
        "screen_ifov_arcsec": screen_ifov_arcsec(screen, model),
        "unmatched_dots": matches.unmatched_dots,
        "outside_dots": matches.outside_dots,
        "unmatched_spots": matches.unmatched_spots,
        "held_out_rms_arcsec": {str(k): v for k, v in held_out.items()},
    }
    metadata = dict(metadata)
    metadata.update(
        degree=int(model.degree),
        patterns=len(plan.patterns),
        robust=robust,
        pattern_settings=asdict(plan.settings),
    )
    calibration = Calibration(screen, camera, model, metadata, statistics)
    return CalibrationRun(
        calibration, los_screen, los_camera, residual_arcsec, residual_px, held_out
    )


def calibration_dot_patterns(
    screen: ScreenCamera, camera: CameraIntrinsics, settings: PatternSettings
) -> list[DotPattern]:
    """The calibration patterns of these settings for this screen camera and camera."""
    region = visible_region(screen, camera, settings.margin_px)
    split = settings.split
    if split is None:
        camera_px_per_screen_px = camera.camera_matrix[0, 0] / abs(screen.focal_px)
        split = split_for_spacing(
            settings.step_px,
            settings.min_spacing_camera_px,
            camera_px_per_screen_px,
            settings.jitter_fraction,
        )
    return calibration_patterns(
        region, settings.step_px, split, settings.jitter_fraction, settings.copies, settings.seed
    )


def calibrate_bench(
    bench: Bench,
    profile: str = "sim",
    degree: int | None = None,
    model_kind: str = "polynomial",
    robust: Robust = None,
    intrinsics: CameraIntrinsics | None = None,
    patterns: PatternSettings = PatternSettings(),
    session_dir: str | Path | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    save_frames: bool = False,
) -> CalibrationRun:
    """Calibrate a bench; `degree` None selects it by held-out error (section 5.2).

    `intrinsics` overrides the camera's own (e.g. from an OpenCV calibration file);
    `profile` and the bench's identity (bench_match.bench_metadata) are recorded in the metadata.
    """
    if degree is not None:
        check_degree(degree)  # before the acquisition, not after it
    plan = plan_calibration(bench, intrinsics, patterns)
    exposure_us = session_exposure(bench, plan.jobs[0].frame, session_dir)
    settings = {"profile": profile, "seed": bench_seed(bench), "exposure_us": exposure_us}
    captures = acquire(bench, plan.jobs, session_dir, progress, cancel, save_frames, settings)
    return fit_calibration(
        plan,
        match_plan(plan, captures),
        bench_metadata(bench, profile),
        degree,
        model_kind,
        robust,
    )
