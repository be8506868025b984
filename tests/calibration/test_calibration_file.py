import json

import numpy as np
import pytest

from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics, save_opencv_intrinsics
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.errors import RetinaError

from .synthetic import SyntheticFacility, camera_25mm, grid_los


@pytest.fixture
def calibration():
    los = grid_los(20)
    model, _ = fit_error_model(los, SyntheticFacility().forward(los), degree=4)
    metadata = {"bench": "sim", "seed": 3, "temperature_c": 21.5, "degree": 4}
    return Calibration(
        ScreenCamera(1920, 1200, -5661.0), camera_25mm(), model, metadata, {"points": 400}
    )


def test_round_trip_keeps_model_and_metadata(tmp_path, calibration):
    path = calibration.save(tmp_path / "calib.json")
    again = load_calibration(path)
    los = grid_los(7)
    assert np.array_equal(again.model.inverse(los), calibration.model.inverse(los))
    assert again.metadata == calibration.metadata and again.screen == calibration.screen
    assert np.array_equal(again.camera.camera_matrix, calibration.camera.camera_matrix)
    assert json.loads(path.read_text())["format_version"] == 1


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format_version=99), "format_version 99"),
        (lambda d: d.update(kind="other"), "not a RETINA calibration"),
        (lambda d: d.pop("camera"), "'camera' is missing"),
        (lambda d: d["model"].update(kind="spline"), "unknown error model"),
        (
            lambda d: d["model"]["inverse"].update(coefficients=[[1, 2]]),
            r"'model.inverse.coefficients' has shape \(1, 2\), expected 15 x 2",
        ),
    ],
)
def test_bad_files_are_refused_with_a_clear_message(tmp_path, calibration, edit, message):
    data = calibration.to_dict()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(RetinaError, match=message):
        load_calibration(path)


def test_missing_and_non_json_files(tmp_path):
    with pytest.raises(RetinaError, match="retina calibrate"):
        load_calibration(tmp_path / "absent.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(RetinaError, match="junk.json: not a calibration file: invalid JSON"):
        load_calibration(tmp_path / "junk.json")


def test_opencv_intrinsics_file_round_trip(tmp_path):
    camera = camera_25mm()
    path = save_opencv_intrinsics(camera, tmp_path / "camera.yaml")
    again = load_opencv_intrinsics(path)
    assert np.allclose(again.camera_matrix, camera.camera_matrix)
    assert np.allclose(again.dist_coeffs, camera.dist_coeffs)
    assert (again.width, again.height) == (2048, 1536)


def test_opencv_file_without_camera_matrix_is_refused(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("%YAML:1.0\n---\nimage_width: 10\n")
    with pytest.raises(RetinaError, match="camera_matrix"):
        load_opencv_intrinsics(path)
