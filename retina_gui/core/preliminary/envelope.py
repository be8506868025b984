"""Envelope of the cameras a facility accommodates (paper section 4.3, Figure feasibleCameras).

Over a grid of camera focal lengths and sensor diagonals: the diagonal full-cone FoV
2 atan(diag / (2 f_cam)), the pupil f_cam / F#, the design class of (f_r, f_c) at that FoV and
pupil, and the optical performance index L%max.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import (
    DEFAULT_LIMITS,
    FacilityLimits,
    class_array,
    evaluate_design,
    file_axis,
    grid_axis,
    limit_keys,
    limits_from_arrays,
    limits_to_arrays,
    read_npz,
    write_npz,
)
from retina_gui.core.preliminary.paraxial import check_positive
from retina_gui.core.storage.schema import check_array, scalar

# Standard sensor formats: (width, height) in mm of the optical-format name; diagonals 6.0, 8.0,
# 8.93, 11.0 and 16.0 mm.
SENSOR_FORMATS_MM: dict[str, tuple[float, float]] = {
    '1/3"': (4.8, 3.6),
    '1/2"': (6.4, 4.8),
    '1/1.8"': (7.18, 5.32),
    '2/3"': (8.8, 6.6),
    '1"': (12.8, 9.6),
}
LIMIT_PREFIX = "limit_"  # the facility's limits in an envelope file (pupil_mm is the camera's)


def sensor_diagonals_mm() -> dict[str, float]:
    """Diagonal of each standard sensor format, in mm."""
    return {name: float(np.hypot(*size)) for name, size in SENSOR_FORMATS_MM.items()}


def camera_fov_deg(camera_focal_mm: ArrayLike, sensor_diagonal_mm: ArrayLike) -> NDArray:
    """Diagonal full-cone FoV 2 atan(diag / (2 f_cam)) in degrees."""
    f_cam = check_positive("camera focal length", camera_focal_mm)
    diagonal = check_positive("sensor diagonal", sensor_diagonal_mm)
    return np.degrees(2 * np.arctan(diagonal / (2 * f_cam)))


@dataclass(frozen=True)
class CameraEnvelope:
    """Per camera (focal length i, sensor diagonal j): FoV, class code, L%max and s_cam."""

    relay_focal_mm: float
    collimator_focal_mm: float
    f_number: float
    limits: FacilityLimits
    camera_focal_mm: NDArray[np.float64]
    sensor_diagonal_mm: NDArray[np.float64]
    fov_deg: NDArray[np.float64]
    pupil_mm: NDArray[np.float64]
    classes: NDArray[np.int8]
    lens_usage_pct: NDArray[np.float64]
    camera_distance_mm: NDArray[np.float64]

    def save(self, path: str | Path) -> None:
        """Write the envelope as .npz with its parameters and format_version."""
        write_npz(
            path,
            "camera_envelope",
            relay_focal_mm=self.relay_focal_mm,
            collimator_focal_mm=self.collimator_focal_mm,
            f_number=self.f_number,
            camera_focal_mm=self.camera_focal_mm,
            sensor_diagonal_mm=self.sensor_diagonal_mm,
            fov_deg=self.fov_deg,
            pupil_mm=self.pupil_mm,
            classes=self.classes,
            lens_usage_pct=self.lens_usage_pct,
            camera_distance_mm=self.camera_distance_mm,
            **limits_to_arrays(self.limits, LIMIT_PREFIX),
        )


def camera_envelope(
    relay_focal_mm: float,
    collimator_focal_mm: float,
    camera_focal_mm: ArrayLike,
    sensor_diagonal_mm: ArrayLike,
    f_number: float = 2.8,
    limits: FacilityLimits = DEFAULT_LIMITS,
) -> CameraEnvelope:
    """The envelope of a facility (f_r, f_c) over 1-D camera focal-length and diagonal axes.

    The camera pupil is f_cam / F#; `limits.pupil_mm` is not used.
    """
    f_cam = grid_axis("camera focal length", camera_focal_mm)
    diagonal = grid_axis("sensor diagonal", sensor_diagonal_mm)
    check_positive("camera f-number", f_number)
    fov = camera_fov_deg(f_cam[:, None], diagonal[None, :])
    pupil = f_cam / f_number
    design = evaluate_design(relay_focal_mm, collimator_focal_mm, fov, limits, pupil[:, None])
    return CameraEnvelope(
        relay_focal_mm=float(relay_focal_mm),
        collimator_focal_mm=float(collimator_focal_mm),
        f_number=float(f_number),
        limits=limits,
        camera_focal_mm=f_cam,
        sensor_diagonal_mm=diagonal,
        fov_deg=fov,
        pupil_mm=pupil,
        classes=design.violations.classes(),
        lens_usage_pct=design.rays.lens_usage_pct,
        camera_distance_mm=np.asarray(design.rays.camera_distance_mm),
    )


def load_camera_envelope(path: str | Path) -> CameraEnvelope:
    """Read an envelope written by CameraEnvelope.save, its grids checked against its axes."""
    scalars = ["relay_focal_mm", "collimator_focal_mm", "f_number"]
    arrays = [item.name for item in fields(CameraEnvelope) if item.name not in scalars + ["limits"]]
    data = read_npz(path, "camera_envelope", scalars + arrays + limit_keys(LIMIT_PREFIX))
    values = {name: float(scalar(path, name, data[name], "fiu", positive=True)) for name in scalars}
    focal = file_axis(path, "camera_focal_mm", data["camera_focal_mm"])
    diagonal = file_axis(path, "sensor_diagonal_mm", data["sensor_diagonal_mm"])
    grid = (focal.size, diagonal.size)
    with np.errstate(over="ignore"):  # a subnormal focal length: a FoV of 180 deg, refused below
        fov = camera_fov_deg(focal[:, None], diagonal[None, :])
    derived = {
        "fov_deg": (grid, fov),
        "pupil_mm": ((focal.size,), focal / values["f_number"]),
    }
    for name, (shape, expected) in derived.items():
        found = check_array(path, name, data[name], shape=shape)
        if not np.allclose(found, expected, rtol=1e-9, atol=0):
            raise RetinaError(
                f"{path}: {name!r} does not follow from the camera axes and f-number; "
                "re-create the file"
            )
    for name in ("lens_usage_pct", "camera_distance_mm"):
        check_array(path, name, data[name], shape=grid, minimum=0.0)
    return CameraEnvelope(
        **values,
        limits=limits_from_arrays(data, LIMIT_PREFIX, path),
        camera_focal_mm=focal,
        sensor_diagonal_mm=diagonal,
        fov_deg=data["fov_deg"],
        pupil_mm=data["pupil_mm"],
        classes=class_array(path, "classes", data["classes"], grid),
        lens_usage_pct=data["lens_usage_pct"],
        camera_distance_mm=data["camera_distance_mm"],
    )


def sensor_focal_ranges_mm(
    relay_focal_mm: float,
    collimator_focal_mm: float,
    camera_focal_mm: ArrayLike,
    f_number: float = 2.8,
    limits: FacilityLimits = DEFAULT_LIMITS,
) -> dict[str, tuple[float, float] | None]:
    """Per standard sensor format, the shortest and longest sampled camera focal length that the
    facility serves (None if none is), from an envelope at the exact format diagonals."""
    names, diagonals = zip(*sensor_diagonals_mm().items(), strict=True)
    envelope = camera_envelope(
        relay_focal_mm, collimator_focal_mm, camera_focal_mm, diagonals, f_number, limits
    )
    ranges: dict[str, tuple[float, float] | None] = {}
    for name, served in zip(names, (envelope.classes == 0).T, strict=True):
        focal = envelope.camera_focal_mm[served]
        ranges[name] = (float(focal.min()), float(focal.max())) if focal.size else None
    return ranges
