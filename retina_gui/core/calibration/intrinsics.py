"""Camera intrinsics from an OpenCV calibration file (cv2.FileStorage YAML/XML/JSON)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from hardware.base import CameraIntrinsics
from hardware.config import read_text
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import check_array

DIST_SIZES = (4, 5, 8, 12, 14)  # OpenCV's distortion models
MAX_SIDE_PX = 100_000
ADVICE = "export it again from the camera calibration"


def load_opencv_intrinsics(path: str | Path) -> CameraIntrinsics:
    """camera_matrix, distortion_coefficients, image_width and image_height of an OpenCV file,
    checked to be a pinhole camera whose distortion undistorts the image corners."""
    path = Path(path)
    text = read_text(path, "camera calibration file", RetinaError)
    not_storage = f"{path} is not an OpenCV FileStorage file (YAML, XML or JSON)"
    try:  # OpenCV's parser reports a syntax error as cv2.error (SystemError from the binding)
        storage = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError):
        raise RetinaError(f"{not_storage}: its syntax is broken; {ADVICE}") from None
    if not storage.isOpened():
        raise RetinaError(f"{not_storage}; {ADVICE}")
    try:
        matrix = _matrix(storage, "camera_matrix", path)
        dist = _matrix(storage, "distortion_coefficients", path)
        width = _side(storage, "image_width", path)
        height = _side(storage, "image_height", path)
    finally:
        storage.release()
    if matrix.shape != (3, 3):
        raise RetinaError(f"{path}: 'camera_matrix' is {matrix.shape}, expected 3 x 3; {ADVICE}")
    if dist.size not in DIST_SIZES or dist.ndim != 1 and 1 not in dist.shape:
        raise RetinaError(
            f"{path}: 'distortion_coefficients' is {dist.shape}, expected a row or column of "
            f"{', '.join(map(str, DIST_SIZES))} values; {ADVICE}"
        )
    camera = CameraIntrinsics(matrix, dist.ravel(), width, height)
    check_intrinsics(camera, path, "camera_matrix", ADVICE)
    return camera


def _side(storage: cv2.FileStorage, key: str, path: Path) -> int:
    node = storage.getNode(key)
    value = int(node.real()) if node.isInt() else None
    if value is None or not 0 < value <= MAX_SIDE_PX:
        found = "nothing" if node.empty() else repr(node.string() or node.real())
        raise RetinaError(
            f"{path}: {key!r} must be a whole number of pixels in 1..{MAX_SIDE_PX}, got {found}; "
            f"{ADVICE}"
        )
    return value


def _matrix(storage: cv2.FileStorage, key: str, path: Path) -> np.ndarray:
    """An opencv-matrix (rows, cols) or opencv-nd-matrix (sizes) node, read element by element:
    OpenCV's own FileNode.mat() trusts the sizes and corrupts memory when the data disagrees."""
    node = storage.getNode(key)
    expected = f"an opencv-matrix with rows, cols, dt and data; {ADVICE}"
    if not node.isMap():
        raise RetinaError(
            f"{path}: {key!r} is {'missing' if node.empty() else 'no matrix'}, expected {expected}"
        )
    if node.getNode("sizes").empty():
        sizes = [node.getNode("rows"), node.getNode("cols")]
    else:
        sizes_node = node.getNode("sizes")
        sizes = (
            [sizes_node.at(i) for i in range(sizes_node.size())]
            if sizes_node.isSeq()
            else [sizes_node]
        )
    if not all(size.isInt() and 0 < size.real() <= 16 for size in sizes):
        raise RetinaError(
            f"{path}: {key!r} has no valid rows and cols (or sizes), expected {expected}"
        )
    shape = tuple(int(size.real()) for size in sizes)
    data = node.getNode("data")
    values = [data.at(i) for i in range(data.size())] if data.isSeq() else [data]
    if len(values) != math.prod(shape) or not all(v.isReal() or v.isInt() for v in values):
        raise RetinaError(
            f"{path}: {key!r} data holds {data.size()} entries, not the {math.prod(shape)} numbers "
            f"its size {shape} needs; {ADVICE}"
        )
    return check_array(
        path, key, np.array([v.real() for v in values]).reshape(shape), advice=ADVICE
    )


def check_intrinsics(camera: CameraIntrinsics, path: Path, key: str, advice: str) -> None:
    """RetinaError naming `path` and `key` unless `camera` is a pinhole camera: positive focal
    lengths, the principal point on the image, no projective row, distortion coefficients of an
    OpenCV model that take the image corners to finite points."""
    (fx, _, cx), (zero, fy, cy), last = camera.camera_matrix
    problems = []
    if camera.dist_coeffs.size not in DIST_SIZES:
        problems.append(f"distortion must have {', '.join(map(str, DIST_SIZES))} coefficients")
    if not (fx > 0 and fy > 0):
        problems.append(f"focal lengths fx = {fx:g}, fy = {fy:g} px must be > 0")
    if not (0 <= cx <= camera.width and 0 <= cy <= camera.height):
        problems.append(f"principal point ({cx:g}, {cy:g}) must lie on the image")
    if zero != 0 or not np.array_equal(last, [0.0, 0.0, 1.0]):
        problems.append("its second row must start with 0 and its last row be [0, 0, 1]")
    if not problems:
        w, h = camera.width, camera.height
        corners = np.array([[[0.0, 0.0]], [[w, 0.0]], [[0.0, h]], [[w, h]]])
        with np.errstate(all="ignore"):
            undistorted = cv2.undistortPoints(corners, camera.camera_matrix, camera.dist_coeffs)
        if not np.all(np.isfinite(undistorted)):
            problems.append("its distortion sends the image corners to infinity")
    if problems:
        raise RetinaError(f"{path}: {key!r} is no pinhole camera: {'; '.join(problems)}; {advice}")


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
