"""The facility projection model of paper section 5.1: screen camera K_s, LoSes, camera projection.

Lines of sight (LoS) are handled as (N, 2) arrays of their first two components: the third is 1
(the paper's l^T s3 = 1), i.e. normalised image coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import Bench, CameraIntrinsics
from hardware.coverage import facility_margin_mm, filled_height_mm
from hardware.presets import load_camera_preset
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.paraxial import magnification

ARCSEC_PER_RAD = 180 / np.pi * 3600
# iterate cv2.undistortPoints to convergence, not its default 5 fixed iterations
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def as_points(xy: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """`xy` as a float (N, 2) array; RetinaError naming `name` when it is not N x 2 and finite."""
    array = np.asarray(xy, dtype=float)
    if array.ndim == 1 and array.size == 2:
        array = array.reshape(1, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise RetinaError(f"{name} must be an (N, 2) array of x, y pairs, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise RetinaError(f"{name} contains NaN or infinite values; drop them before calling")
    return array


@dataclass(frozen=True)
class ScreenCamera:
    """The screen camera K_s: principal point at the screen centre, focal length in screen pixels.

    `focal_px` is signed: negative when the facility shows the screen rotated 180 deg in the camera
    (the inverting two-lens facility), positive for a collimator-only facility.
    """

    width: int
    height: int
    focal_px: float

    @property
    def matrix(self) -> NDArray[np.float64]:
        cx, cy = (self.width - 1) / 2, (self.height - 1) / 2
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])

    @property
    def centre_px(self) -> NDArray[np.float64]:
        return np.array([(self.width - 1) / 2, (self.height - 1) / 2])

    def los(self, xy_screen_px: ArrayLike) -> NDArray[np.float64]:
        """Screen LoS l_s = K_s^-1 [u, v, 1] (section 5.2), as (N, 2)."""
        return (as_points(xy_screen_px, "screen pixels") - self.centre_px) / self.focal_px

    def pixels(self, los: ArrayLike) -> NDArray[np.float64]:
        """Screen pixel coordinates K_s l of screen LoSes."""
        return as_points(los, "screen LoS") * self.focal_px + self.centre_px

    @property
    def ifov_arcsec(self) -> float:
        """Angular size of one screen pixel in the screen camera."""
        return float(ARCSEC_PER_RAD / abs(self.focal_px))


def screen_camera(
    width: int,
    height: int,
    pitch_mm: float,
    collimator_focal_mm: float,
    fov_deg: float | None,
    inverted: bool,
    coverage_margin_mm: float = 0.0,
) -> ScreenCamera:
    """K_s with the facility camera's FoV: f_s = f_c / (|M| pitch_s), sign -1 when inverted.

    For a two-lens facility M is the paraxial magnification that fits the screen's short side to
    `fov_deg` with `coverage_margin_mm` off each edge (hardware.coverage); a collimator-only
    facility (fov_deg None) has the screen in the collimator's focal plane, i.e. |M| = 1.
    """
    if width <= 0 or height <= 0 or pitch_mm <= 0:
        raise RetinaError(
            f"screen size {width}x{height} px and pitch {pitch_mm} mm must be positive; "
            "check the display settings of the bench profile"
        )
    screen_height_mm = filled_height_mm(height * pitch_mm, coverage_margin_mm)
    m = (
        1.0
        if fov_deg is None
        else abs(float(magnification(collimator_focal_mm, fov_deg, screen_height_mm)))
    )
    focal_px = collimator_focal_mm / (m * pitch_mm)
    return ScreenCamera(width=width, height=height, focal_px=-focal_px if inverted else focal_px)


def screen_camera_for_bench(bench: Bench) -> ScreenCamera:
    """The nominal K_s of a bench from its display and its nominal optics (never hidden truth)."""
    optics = bench.optics
    two_lens = optics.relay is not None
    return screen_camera(
        bench.display.width,
        bench.display.height,
        bench.display.pixel_pitch_mm,
        optics.collimator.focal_mm,
        optics.design_fov_deg if two_lens else None,
        inverted=two_lens,
        coverage_margin_mm=bench_margin_mm(bench),
    )


def bench_margin_mm(bench: Bench) -> float:
    """The coverage margin (mm on the screen) the bench's nominal design keeps."""
    preset = load_camera_preset(bench.optics.camera_preset)
    display = bench.display
    return facility_margin_mm(
        bench.optics,
        preset.sensor_width_mm / preset.sensor_height_mm,
        display.height * display.pixel_pitch_mm,
    )


def ideal_camera_matrix(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """K_f: the camera matrix without distortion."""
    return np.asarray(intrinsics.camera_matrix, dtype=float)


def camera_los(xy_camera_px: ArrayLike, intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Camera LoS l_f,d of distorted camera pixels: undistorted with the camera's intrinsics."""
    points = as_points(xy_camera_px, "camera pixels").reshape(-1, 1, 2)
    undistorted = cv2.undistortPoints(
        points,
        ideal_camera_matrix(intrinsics),
        np.asarray(intrinsics.dist_coeffs, dtype=float),
        criteria=UNDISTORT_CRITERIA,
    )
    return undistorted.reshape(-1, 2)


def project_distorted(los: ArrayLike, intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Distorted camera pixels of camera LoSes (the camera's own projection F)."""
    los = as_points(los, "camera LoS")
    object_points = np.column_stack([los, np.ones(len(los))]).reshape(-1, 1, 3)
    pixels, _ = cv2.projectPoints(
        object_points,
        np.zeros(3),
        np.zeros(3),
        ideal_camera_matrix(intrinsics),
        np.asarray(intrinsics.dist_coeffs, dtype=float),
    )
    return pixels.reshape(-1, 2)


def project_ideal(los: ArrayLike, intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Non-homogeneous K_f l: camera pixels of LoSes through the ideal (undistorted) camera."""
    los = as_points(los, "camera LoS")
    k = ideal_camera_matrix(intrinsics)
    return np.column_stack(
        [k[0, 0] * los[:, 0] + k[0, 1] * los[:, 1] + k[0, 2], k[1, 1] * los[:, 1] + k[1, 2]]
    )


def camera_ifov_arcsec(intrinsics: CameraIntrinsics) -> float:
    """Angular size of one camera pixel at the principal point (mean of both axes)."""
    k = ideal_camera_matrix(intrinsics)
    return float(ARCSEC_PER_RAD * 0.5 * (1 / k[0, 0] + 1 / k[1, 1]))
