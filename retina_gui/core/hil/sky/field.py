"""The catalogue stars a camera sees at an attitude: a cone around the boresight from the k-d
tree, then the calibrated camera model (distortion included) keeps those that land on the sensor.

Attitudes are scipy Rotations ICRS -> camera: `attitude.apply(v_icrs)` is the star's direction in
the camera frame (+x along columns, +y along rows, +z the boresight).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.hil.sky.catalogue import StarCatalogue
from retina_gui.core.hil.sky.geometry import BORESIGHT, chord

BORDER_SAMPLES = 33  # points per sensor side where the cone radius is sampled


def sensor_border_los(intrinsics: CameraIntrinsics, grow_px: float = 0.0) -> NDArray[np.float64]:
    """Unit vectors (camera frame) of points along the sensor's outer edge, grown by `grow_px`."""
    lo, hi_x, hi_y = (
        -0.5 - grow_px,
        intrinsics.width - 0.5 + grow_px,
        intrinsics.height - 0.5 + grow_px,
    )
    t = np.linspace(0, 1, BORDER_SAMPLES)
    xs, ys = lo + t * (hi_x - lo), lo + t * (hi_y - lo)
    border = np.concatenate(
        [
            np.column_stack([xs, np.full_like(xs, lo)]),
            np.column_stack([xs, np.full_like(xs, hi_y)]),
            np.column_stack([np.full_like(ys, lo), ys]),
            np.column_stack([np.full_like(ys, hi_x), ys]),
        ]
    )
    los = np.column_stack([camera_los(border, intrinsics), np.ones(len(border))])
    return los / np.linalg.norm(los, axis=1, keepdims=True)


def sensor_cone_rad(intrinsics: CameraIntrinsics, grow_px: float = 0.0) -> float:
    """Half-angle of the cone around the boresight that holds the whole sensor."""
    return float(np.max(np.arccos(np.clip(sensor_border_los(intrinsics, grow_px)[:, 2], -1, 1))))


def sensor_diagonal_rad(intrinsics: CameraIntrinsics) -> float:
    """The widest angle between two points of the sensor (the diagonal full-cone FoV)."""
    border = sensor_border_los(intrinsics)
    return float(np.arccos(np.clip(np.min(border @ border.T), -1, 1)))


def stars_in_field(
    catalogue: StarCatalogue,
    attitude: Rotation,
    intrinsics: CameraIntrinsics,
    margin_px: float = 0.0,
) -> NDArray[np.intp]:
    """Rows of the catalogue stars whose projection falls on the sensor (x in [-0.5, width - 0.5],
    y likewise) at least `margin_px` inside its edge (a negative margin reaches past it)."""
    cone = sensor_cone_rad(intrinsics, max(0.0, -margin_px))
    boresight_icrs = attitude.inv().apply(BORESIGHT)
    near = np.asarray(catalogue.tree.query_ball_point(boresight_icrs, float(chord(cone))), np.intp)
    if near.size == 0:
        return near
    camera = attitude.apply(catalogue.vectors[near])
    near, camera = near[camera[:, 2] > 0], camera[camera[:, 2] > 0]
    if near.size == 0:
        return near
    xy = project_distorted(camera[:, :2] / camera[:, 2:], intrinsics)
    low = -0.5 + margin_px
    on = np.all(
        (xy >= low)
        & (xy <= [intrinsics.width - 0.5 - margin_px, intrinsics.height - 0.5 - margin_px]),
        axis=1,
    )
    return np.sort(near[on])


def project_stars(
    catalogue: StarCatalogue,
    rows: ArrayLike,
    attitude: Rotation,
    intrinsics: CameraIntrinsics,
) -> NDArray[np.float64]:
    """Camera pixels (distorted, (N, 2)) of catalogue rows at an attitude; rows in front only."""
    camera = attitude.apply(catalogue.vectors[np.asarray(rows, dtype=np.intp)])
    return project_distorted(camera[:, :2] / camera[:, 2:], intrinsics)


def close_doubles(xy_px: ArrayLike, separation_px: float) -> NDArray[np.bool_]:
    """Stars with another star closer than `separation_px` on the sensor: the pairs the camera
    cannot split, reported in the truth rather than counted as compensation errors."""
    xy = np.asarray(xy_px, dtype=float).reshape(-1, 2)
    pairs = cKDTree(xy).query_pairs(separation_px, output_type="ndarray")
    double = np.zeros(len(xy), bool)
    double[pairs.ravel()] = True
    return double


@dataclass(frozen=True)
class FieldStars:
    """The truth of one frame's stars: catalogue rows, ids, camera pixels, magnitudes, and
    whether each one is part of a double the camera cannot split."""

    rows: NDArray[np.intp]
    ids: NDArray[np.int64]
    xy_px: NDArray[np.float64]
    magnitudes: NDArray[np.float64]
    double: NDArray[np.bool_]


def field_stars(
    catalogue: StarCatalogue,
    attitude: Rotation,
    intrinsics: CameraIntrinsics,
    margin_px: float = 0.0,
    double_separation_px: float = 2.0,
) -> FieldStars:
    """The stars on the sensor at `attitude` (stars_in_field), projected, doubles flagged."""
    rows = stars_in_field(catalogue, attitude, intrinsics, margin_px)
    xy = project_stars(catalogue, rows, attitude, intrinsics) if rows.size else np.zeros((0, 2))
    return FieldStars(
        rows=rows,
        ids=catalogue.ids[rows],
        xy_px=xy,
        magnitudes=catalogue.magnitudes[rows],
        double=close_doubles(xy, double_separation_px),
    )
