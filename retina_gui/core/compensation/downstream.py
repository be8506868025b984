"""Downstream compensation: camera centroids or whole frames corrected after acquisition.

A spot seen at distorted camera pixel x has camera LoS l_f,d = undistort(x) and screen LoS
D^-1(l_f,d): the direction the scene meant. Re-projected through the camera's own projection, it
is where the camera would have seen it without the facility (in orbit).
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.compensation.remap import PrecomputedRemap


def downstream_los(calibration: Calibration, xy_camera_px: ArrayLike) -> NDArray[np.float64]:
    """Scene LoSes D^-1(undistort(x)) of camera centroids, (N, 2) with third component 1."""
    return calibration.model.inverse(camera_los(xy_camera_px, calibration.camera))


def downstream_centroids(calibration: Calibration, xy_camera_px: ArrayLike) -> NDArray[np.float64]:
    """Camera pixels where the centroids would lie without the facility's errors."""
    return project_distorted(downstream_los(calibration, xy_camera_px), calibration.camera)


MAP_STEP_PX = 16  # the warp is smooth: evaluate it every 16 px, interpolate with cubic splines


def smooth_pixel_map(
    warp: Callable[[NDArray[np.float64]], NDArray[np.float64]], width: int, height: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Maps (map_x, map_y) of a smooth pixel warp over a width x height frame: the warp on a
    coarse grid reaching past every border, interpolated by bicubic splines on the full grid."""
    nodes_x = np.arange(-2 * MAP_STEP_PX, width + 3 * MAP_STEP_PX, MAP_STEP_PX, dtype=float)
    nodes_y = np.arange(-2 * MAP_STEP_PX, height + 3 * MAP_STEP_PX, MAP_STEP_PX, dtype=float)
    gx, gy = np.meshgrid(nodes_x, nodes_y)
    coarse = warp(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape + (2,))
    full_x, full_y = np.arange(width, dtype=float), np.arange(height, dtype=float)
    return tuple(
        RectBivariateSpline(nodes_y, nodes_x, coarse[:, :, axis])(full_y, full_x).astype(np.float32)
        for axis in range(2)
    )


class DownstreamCompensator(PrecomputedRemap):
    """Resamples whole camera frames as the camera would see the scene without the facility."""

    def __init__(self, calibration: Calibration, interpolation: int = cv2.INTER_LINEAR) -> None:
        camera = calibration.camera

        def seen_at(c: NDArray[np.float64]) -> NDArray[np.float64]:
            # in-orbit pixel c -> its LoS -> where the facility shows that LoS in the camera
            return project_distorted(calibration.model.forward(camera_los(c, camera)), camera)

        map_x, map_y = smooth_pixel_map(seen_at, camera.width, camera.height)
        super().__init__(map_x, map_y, interpolation, "use the calibration of this camera")
