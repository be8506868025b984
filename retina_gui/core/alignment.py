"""Bench alignment measurements from a camera frame of a jittered dot grid shown on the display.

The nominal facility maps a screen pixel p to the camera LoS l_s = K_s^-1 p (section 5.1, the
screen camera with the camera's FoV); a perfectly aligned bench shows each dot at the camera pixel
F(l_s). Fitting the similarity l_f = s R(theta) l_s + t between the detected and the nominal LoSes
gives the alignment errors: magnification error 100 (s - 1) %, rotation theta, boresight offset
(where the screen centre lands, in camera pixels, from the principal point). The dots are matched
by the calibration's association, so a bench far from its design (stages millimetres off, a
boresight several dot spacings away, a degree of roll) still measures. The focus metric is
the median Gaussian-equivalent spot sigma sqrt(flux / (2 pi peak)) (px) of the unsaturated spots:
it grows with defocus.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import Bench, CameraIntrinsics
from retina_gui.core.calibration.acquisition import show_and_grab
from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.calibration.projection import (
    ScreenCamera,
    camera_los,
    ideal_camera_matrix,
    project_distorted,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.centroids import Spots, detect_spots
from retina_gui.core.imaging.display_patterns import dot_grid_px
from retina_gui.core.preliminary.lens_systems import compose, free_space, thin_lens

MIN_MATCHED_DOTS = 8  # the association's minimum
COVERAGE_THRESHOLD = 0.5  # a pixel sees the screen above half its lit level
COVERAGE_EXPOSURE_LEVEL = 0.5  # of full scale, for the full-screen frame...
COVERAGE_EXPOSURE_TOLERANCE = 0.4  # ...anywhere from 0.3 to 0.7 unsaturated: the lit share holds
ALIGNMENT_JITTER = 0.15  # of the dot spacing: distinct neighbourhoods for the shift vote


@dataclass(frozen=True)
class AlignmentTolerances:
    boresight_px: float = 5.0
    rotation_deg: float = 0.1
    magnification_pct: float = 0.5
    spot_sigma_px: float = 3.0  # ~ the final design's 10 um RMS spot on 3.45 um pixels


@dataclass(frozen=True)
class AlignmentMeasurement:
    boresight_offset_px: tuple[float, float]
    rotation_deg: float
    magnification_error_pct: float
    spot_sigma_px: float  # nan when every matched spot is saturated
    matched_dots: int
    shown_dots: int
    residual_rms_px: float

    @property
    def boresight_offset_norm_px(self) -> float:
        return float(np.hypot(*self.boresight_offset_px))

    def within(self, tolerances: AlignmentTolerances) -> dict[str, bool]:
        """Which measurement is within its tolerance (the panel's green/red)."""
        return {
            "boresight": self.boresight_offset_norm_px <= tolerances.boresight_px,
            "rotation": abs(self.rotation_deg) <= tolerances.rotation_deg,
            "magnification": abs(self.magnification_error_pct) <= tolerances.magnification_pct,
            "focus": bool(self.spot_sigma_px <= tolerances.spot_sigma_px),
        }

    def as_dict(self) -> dict:
        return asdict(self)


def alignment_dots_px(
    width: int,
    height: int,
    columns: int = 9,
    rows: int = 7,
    margin_frac: float = 0.1,
    seed: int = 0,
    seen: ScreenRegion | None = None,
) -> NDArray[np.float64]:
    """Dot centres (N, 2) on integer pixels for the measurement: the display's dot grid (over
    `seen`, the screen box the camera sees, when given) with each dot jittered by up to
    ALIGNMENT_JITTER of the smaller spacing, so that the association finds a shift of several
    spacings (a periodic grid has no unique one)."""
    x0, y0 = (0.0, 0.0) if seen is None else (seen.x0, seen.y0)
    box_w = width if seen is None else seen.x1 - seen.x0 + 1
    box_h = height if seen is None else seen.y1 - seen.y0 + 1
    grid = dot_grid_px(int(round(box_w)), int(round(box_h)), columns, rows, margin_frac)
    grid = np.rint(grid + [x0, y0])
    spacing = min(np.ptp(grid[:, 0]) / max(columns - 1, 1), np.ptp(grid[:, 1]) / max(rows - 1, 1))
    rng = np.random.default_rng(seed)
    jittered = grid + rng.uniform(-ALIGNMENT_JITTER, ALIGNMENT_JITTER, grid.shape) * spacing
    return np.clip(np.rint(jittered), 0, [width - 1, height - 1])


def spot_sigma_px(flux_dn: ArrayLike, peak_above_background_dn: ArrayLike) -> NDArray:
    """Sigma of the Gaussian with this flux and peak: flux = 2 pi sigma^2 peak."""
    peak = np.maximum(np.asarray(peak_above_background_dn, dtype=float), 1e-9)
    return np.sqrt(np.asarray(flux_dn, dtype=float) / (2 * np.pi * peak))


def match_dots(
    image: ArrayLike, screen_los: NDArray, intrinsics: CameraIntrinsics
) -> tuple[Spots, NDArray, NDArray]:
    """The camera frame's spots and the (dot, spot) index pairs that match the dots of these
    nominal LoSes (the calibration's association, robust to a bench far from its design)."""
    spots = detect_spots(image)
    if len(spots) < MIN_MATCHED_DOTS:
        raise RetinaError(
            f"only {len(spots)} spots found in the camera frame (need {MIN_MATCHED_DOTS}): check "
            "that the dot grid is on the display, the exposure, and that the camera sees the screen"
        )
    expected_px = project_distorted(screen_los, intrinsics)
    height, width = np.shape(image)[:2]
    try:
        matched = associate(expected_px, spots.xy_px, (width, height))
    except RetinaError as error:
        raise RetinaError(
            f"the dots could not be matched to their nominal places ({error}); set the stages "
            "near their targets and check that the camera sees the screen"
        ) from None
    return spots, matched.dot_index, matched.spot_index


def measure_alignment(
    image: ArrayLike,
    screen_dots_px: ArrayLike,
    screen_camera: ScreenCamera,
    intrinsics: CameraIntrinsics,
    saturation_dn: float | None = None,
) -> AlignmentMeasurement:
    """Alignment errors from a camera frame of `screen_dots_px` shown on the display.

    Spots reaching `saturation_dn` still give centroids but not the focus metric.
    """
    dots = np.asarray(screen_dots_px, dtype=float)
    screen_los = screen_camera.los(dots)
    spots, expected_index, detected_index = match_dots(image, screen_los, intrinsics)
    measured_los = camera_los(spots.xy_px[detected_index], intrinsics)
    nominal_los = screen_los[expected_index]
    transform, _ = cv2.estimateAffinePartial2D(
        nominal_los.reshape(-1, 1, 2), measured_los.reshape(-1, 1, 2), method=cv2.LMEDS
    )
    if transform is None:
        raise RetinaError("the dot grid could not be fitted; check that the dots are not aligned")
    a, b = transform[0, 0], transform[1, 0]
    scale = float(np.hypot(a, b))
    k = ideal_camera_matrix(intrinsics)
    focal_px = np.array([k[0, 0], k[1, 1]])
    fitted = nominal_los @ transform[:, :2].T + transform[:, 2]
    residual_px = (fitted - measured_los) * focal_px
    peak = spots.peak_dn[detected_index]
    unsaturated = peak < saturation_dn if saturation_dn is not None else np.ones(len(peak), bool)
    sigma = spot_sigma_px(
        spots.flux_dn[detected_index][unsaturated], peak[unsaturated] - spots.background_dn
    )
    return AlignmentMeasurement(
        boresight_offset_px=tuple(float(v) for v in transform[:, 2] * focal_px),
        rotation_deg=float(np.degrees(np.arctan2(b, a))),
        magnification_error_pct=100.0 * (scale - 1.0),
        spot_sigma_px=float(np.median(sigma)) if sigma.size else float("nan"),
        matched_dots=len(expected_index),
        shown_dots=len(dots),
        residual_rms_px=float(np.sqrt(np.mean(np.sum(residual_px**2, axis=1)))),
    )


def chief_ray_slope(
    positions_mm: Mapping[str, float],
    collimator_focal_mm: float,
    relay_focal_mm: float | None,
    principal_offsets_mm: Mapping[str, tuple[float, float]] | None = None,
) -> float:
    """du/dy of the chief ray at the camera pupil per mm of screen height: -1/B of screen->pupil.

    Equivalent lenses at the `relay` and `collimator` stage positions (their principal planes
    `principal_offsets_mm[role]` = (front, back) mm from the stage position; none: thin lenses
    at the stages), from the `screen` to the `camera` pupil.
    """
    missing = {"screen", "collimator", "camera"} - set(positions_mm)
    if relay_focal_mm is not None and "relay" not in positions_mm:
        missing.add("relay")
    if missing:
        raise RetinaError(f"stage positions lack {', '.join(sorted(missing))}")
    offsets = principal_offsets_mm or {}

    def planes(role: str) -> tuple[float, float]:
        front, back = offsets.get(role, (0.0, 0.0))
        return positions_mm[role] + front, positions_mm[role] + back

    z = positions_mm["screen"]
    elements = []
    if relay_focal_mm is not None:
        front, z_back = planes("relay")
        elements += [free_space(front - z), thin_lens(relay_focal_mm)]
        z = z_back
    front, z_back = planes("collimator")
    elements += [
        free_space(front - z),
        thin_lens(collimator_focal_mm),
        free_space(positions_mm["camera"] - z_back),
    ]
    return float(-1.0 / compose(*elements)[0, 1])


def predicted_magnification_error_pct(
    positions_mm: Mapping[str, float],
    target_positions_mm: Mapping[str, float],
    collimator_focal_mm: float,
    relay_focal_mm: float | None,
    principal_offsets_mm: Mapping[str, tuple[float, float]] | None = None,
) -> float:
    """Paraxial magnification error of stages at `positions_mm` instead of their targets
    (lenses as chief_ray_slope takes them)."""
    slope = (collimator_focal_mm, relay_focal_mm, principal_offsets_mm)
    actual = chief_ray_slope(positions_mm, *slope)
    nominal = chief_ray_slope(target_positions_mm, *slope)
    return 100.0 * (actual / nominal - 1.0)


def stage_differences_mm(
    positions_mm: Mapping[str, float], targets_mm: Mapping[str, float]
) -> dict[str, float]:
    """Position minus target for every stage that has both."""
    return {
        name: positions_mm[name] - targets_mm[name] for name in targets_mm if name in positions_mm
    }


def lit_fraction(lit: ArrayLike, dark: ArrayLike) -> float:
    """Share of the sensor pixels a full-screen frame lights: those above half the way from the
    dark frame to the frame's lit level (its 99.9th percentile above the dark frame)."""
    signal = np.asarray(lit, dtype=float) - np.asarray(dark, dtype=float)
    level = float(np.percentile(signal, 99.9))
    if not level > 0:
        raise RetinaError(
            "the full-screen frame is no brighter than the dark one: check that the display is "
            "on, the exposure, and that the camera sees the screen"
        )
    return float(np.mean(signal > COVERAGE_THRESHOLD * level))


def measure_sensor_coverage(bench: Bench) -> float:
    """The share of the camera sensor that sees the screen (section 4: all of it), measured on
    the live image: a full-screen frame exposed to half of full scale, then a dark frame at the
    same exposure; the camera's exposure is put back."""
    display, camera = bench.display, bench.camera
    full = np.full((display.height, display.width), (1 << display.bit_depth) - 1)
    full = full.astype(display.current_frame().dtype)
    before = float(camera.exposure_us)
    try:
        exposed = auto_exposure.auto_expose(
            camera,
            COVERAGE_EXPOSURE_LEVEL,
            tolerance=COVERAGE_EXPOSURE_TOLERANCE,
            grab=lambda: show_and_grab(bench, full),
        )
        dark = show_and_grab(bench, np.zeros_like(full))
    finally:
        camera.set_exposure(before)
    return lit_fraction(exposed.frame.data, dark.data)
