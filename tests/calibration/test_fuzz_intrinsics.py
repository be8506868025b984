"""Mutation fuzz of OpenCV intrinsics files (FileStorage YAML, JSON and XML): every mutant is
refused naming the file, or read as a sane camera that undistorts its image corners."""

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from fuzzing import assert_held, fuzz_settings, text_mutants
from hypothesis import given

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics, save_opencv_intrinsics

EXAMPLES = 300
CAMERA = CameraIntrinsics(
    np.array([[2500.0, 0.0, 960.5], [0.0, 2501.0, 600.25], [0.0, 0.0, 1.0]]),
    np.array([-0.12, 0.05, 0.001, -0.0005, 0.002]),
    1920,
    1200,
)
FORMATS = ("yaml", "json", "xml")


def valid_bytes(suffix: str) -> bytes:
    with tempfile.TemporaryDirectory() as directory:
        return save_opencv_intrinsics(CAMERA, Path(directory) / f"camera.{suffix}").read_bytes()


MUTANTS = {f"camera.{suffix}": text_mutants(valid_bytes(suffix)) for suffix in FORMATS}
read = load_opencv_intrinsics


def use(camera: CameraIntrinsics) -> None:
    """A pinhole camera: positive focal lengths, the principal point on the image, finite
    distortion that undistorts the image corners to finite points."""
    matrix, dist = camera.camera_matrix, camera.dist_coeffs
    assert matrix.shape == (3, 3) and np.all(np.isfinite(matrix)), matrix
    assert matrix[0, 0] > 0 and matrix[1, 1] > 0 and np.array_equal(matrix[2], [0, 0, 1]), matrix
    assert 0 <= matrix[0, 2] <= camera.width and 0 <= matrix[1, 2] <= camera.height, matrix
    assert dist.ndim == 1 and dist.size in (4, 5, 8, 12, 14) and np.all(np.isfinite(dist)), dist
    assert 0 < camera.width <= 100_000 and 0 < camera.height <= 100_000
    w, h = camera.width, camera.height
    corners = np.array([[[0.0, 0.0]], [[w, 0.0]], [[0.0, h]], [[w, h]]])
    assert np.all(np.isfinite(cv2.undistortPoints(corners, matrix, dist)))


@pytest.mark.parametrize("suffix", FORMATS)
def test_a_valid_file_reads_back_identically(tmp_path, suffix):
    camera = read(save_opencv_intrinsics(CAMERA, tmp_path / f"camera.{suffix}"))
    assert np.array_equal(camera.camera_matrix, CAMERA.camera_matrix)
    assert np.array_equal(camera.dist_coeffs, CAMERA.dist_coeffs)
    assert (camera.width, camera.height) == (CAMERA.width, CAMERA.height)
    use(camera)


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_fuzz_opencv_intrinsics(name):
    @fuzz_settings(EXAMPLES)
    @given(MUTANTS[name])
    def check(data):
        assert_held(name, data, read, use)

    check()
