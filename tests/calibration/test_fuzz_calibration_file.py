"""Mutation fuzz of calibration files (JSON): every mutant is refused naming the file, or is a
calibration whose error model maps the screen's lines of sight to finite ones, both ways."""

import json

import cv2
import numpy as np
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera

from .synthetic import SyntheticFacility, camera_25mm, grid_los

EXAMPLES = 300
NAME = "calibration.json"
MODEL, _ = fit_error_model(grid_los(12), SyntheticFacility().forward(grid_los(12)), degree=3)
CALIBRATION = Calibration(
    ScreenCamera(1920, 1200, -5661.0), camera_25mm(), MODEL, {"bench": "sim"}, {"points": 144}
)
VALID = CALIBRATION.to_dict()
MUTANTS = st.one_of(
    text_mutants(json.dumps(VALID, indent=1).encode()),
    tree_mutants(VALID, lambda tree: json.dumps(tree).encode()),
)
read = load_calibration


def use(calibration: Calibration) -> None:
    """Compensate the screen's corners: D and D^-1 finite there; the camera a pinhole one."""
    screen = calibration.screen
    assert screen.width > 0 and screen.height > 0 and np.isfinite(screen.focal_px)
    w, h = screen.width, screen.height
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])
    los = screen.los(corners)
    assert np.all(np.isfinite(calibration.model.inverse(calibration.model.forward(los))))
    camera = calibration.camera
    matrix = camera.camera_matrix
    assert matrix.shape == (3, 3) and matrix[0, 0] > 0 and matrix[1, 1] > 0
    pixels = np.array([[[0.0, 0.0]], [[camera.width, camera.height]]])
    assert np.all(np.isfinite(cv2.undistortPoints(pixels, matrix, camera.dist_coeffs)))


def test_a_valid_file_reads_back_identically(tmp_path):
    calibration = read(CALIBRATION.save(tmp_path / NAME))
    assert calibration.screen == CALIBRATION.screen and calibration.metadata == {"bench": "sim"}
    los = grid_los(5)
    assert np.array_equal(calibration.model.inverse(los), MODEL.inverse(los))
    use(calibration)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_calibration_file(data):
    assert_held(NAME, data, read, use)
