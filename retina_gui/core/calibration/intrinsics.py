"""Camera intrinsics from an OpenCV calibration file (cv2.FileStorage YAML/XML/JSON)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from hardware.base import CameraIntrinsics
from retina_gui.core.errors import RetinaError


def load_opencv_intrinsics(path: str | Path) -> CameraIntrinsics:
    """camera_matrix, distortion_coefficients, image_width and image_height of an OpenCV file."""
    path = Path(path)
    not_storage = f"{path} is not an OpenCV FileStorage file (YAML, XML or JSON)"
    if not path.is_file():
        raise RetinaError(f"camera calibration file {path} does not exist")
    try:  # OpenCV's parser reports a syntax error as cv2.error (SystemError from the binding)
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as error:
        raise RetinaError(
            f"{not_storage}: its syntax is broken; export it again from the camera calibration"
        ) from error
    try:
        if not storage.isOpened():
            raise RetinaError(not_storage)
        matrix = storage.getNode("camera_matrix").mat()
        dist = storage.getNode("distortion_coefficients").mat()
        width = storage.getNode("image_width").real()
        height = storage.getNode("image_height").real()
    finally:
        storage.release()
    if matrix is None or matrix.shape != (3, 3):
        raise RetinaError(f"{path}: 'camera_matrix' must be a 3x3 matrix")
    if dist is None or dist.size not in (4, 5, 8, 12, 14):
        raise RetinaError(f"{path}: 'distortion_coefficients' must hold 4, 5, 8, 12 or 14 values")
    if width <= 0 or height <= 0:
        raise RetinaError(f"{path}: 'image_width' and 'image_height' must be positive integers")
    return CameraIntrinsics(
        matrix.astype(float), dist.astype(float).ravel(), int(width), int(height)
    )


def save_opencv_intrinsics(intrinsics: CameraIntrinsics, path: str | Path) -> Path:
    """Write intrinsics in the layout `load_opencv_intrinsics` and OpenCV's samples use."""
    path = Path(path)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", int(intrinsics.width))
    storage.write("image_height", int(intrinsics.height))
    storage.write("camera_matrix", np.asarray(intrinsics.camera_matrix, dtype=float))
    storage.write("distortion_coefficients", np.asarray(intrinsics.dist_coeffs, dtype=float))
    storage.release()
    return path
