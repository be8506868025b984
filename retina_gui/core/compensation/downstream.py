"""Downstream compensation: camera centroids or whole frames corrected after acquisition.

A spot seen at distorted camera pixel x has camera LoS l_f,d = undistort(x) and screen LoS
D^-1(l_f,d): the direction the scene meant. Re-projected through the camera's own projection, it
is where the camera would have seen it without the facility (in orbit).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.errors import RetinaError


def downstream_los(calibration: Calibration, xy_camera_px: ArrayLike) -> NDArray[np.float64]:
    """Scene LoSes D^-1(undistort(x)) of camera centroids, (N, 2) with third component 1."""
    return calibration.model.inverse(camera_los(xy_camera_px, calibration.camera))


def downstream_centroids(calibration: Calibration, xy_camera_px: ArrayLike) -> NDArray[np.float64]:
    """Camera pixels where the centroids would lie without the facility's errors."""
    return project_distorted(downstream_los(calibration, xy_camera_px), calibration.camera)


class DownstreamCompensator:
    """Resamples whole camera frames as the camera would see the scene without the facility."""

    def __init__(self, calibration: Calibration, interpolation: int = cv2.INTER_LINEAR) -> None:
        camera = calibration.camera
        self.width, self.height = camera.width, camera.height
        ys, xs = np.mgrid[0 : camera.height, 0 : camera.width]
        c = np.column_stack([xs.ravel(), ys.ravel()]).astype(np.float64)
        seen = project_distorted(calibration.model.forward(camera_los(c, camera)), camera)
        shape = (camera.height, camera.width)
        self.map_xy, self.map_frac = cv2.convertMaps(
            seen[:, 0].reshape(shape).astype(np.float32),
            seen[:, 1].reshape(shape).astype(np.float32),
            cv2.CV_16SC2,
        )
        self.interpolation = interpolation

    def apply(self, frame: NDArray) -> NDArray:
        frame = np.asarray(frame)
        if frame.shape[:2] != (self.height, self.width):
            raise RetinaError(
                f"the frame is {frame.shape[1]}x{frame.shape[0]} px but the calibration's camera "
                f"is {self.width}x{self.height}: use the calibration of this camera"
            )
        return cv2.remap(
            frame, self.map_xy, self.map_frac, self.interpolation, borderMode=cv2.BORDER_CONSTANT
        )
