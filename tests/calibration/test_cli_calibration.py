import json

import cv2
import numpy as np
import pytest

from hardware.profile import load_bench
from retina_gui.cli import main
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.intrinsics import save_opencv_intrinsics
from retina_gui.core.calibration.projection import ScreenCamera

from .synthetic import SyntheticFacility, camera_25mm, grid_los

pytestmark = pytest.mark.slow

STAT_KEYS = {"mean", "p50", "p95", "p99", "max"}


def run_json(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_calibrate_validate_and_compensate(tmp_path, capsys):
    calib = tmp_path / "calib.json"
    report = tmp_path / "report"
    bench = load_bench("sim", seed=5)
    intrinsics = save_opencv_intrinsics(bench.camera.intrinsics, tmp_path / "camera.yaml")
    bench.close()
    result = run_json(
        capsys,
        [
            "calibrate",
            "--intrinsics",
            str(intrinsics),
            "--robust",
            "huber",
            "--bench",
            "sim",
            "--seed",
            "5",
            "--out",
            str(calib),
            "--degree",
            "5",
            "--report",
            str(report),
            "--json",
        ],
    )
    assert result["degree"] == 5 and result["points"] > 3000
    assert set(result["residual_arcsec"]) == STAT_KEYS == set(result["residual_px"])
    assert result["residual_arcsec"]["p99"] <= 5.0
    assert 27 < result["camera_ifov_arcsec"] < 30 and 30 < result["screen_ifov_arcsec"] < 42
    assert sorted(p.name for p in report.glob("*.png")) == [
        "calibration_2d_pdf.png",
        "calibration_error_field.png",
        "calibration_pdf_cdf.png",
    ]
    saved = json.loads(calib.read_text())
    assert saved["metadata"]["seed"] == 5 and saved["metadata"]["bench"] == "sim"
    assert saved["metadata"]["robust"] == "huber"
    assert set(saved["metadata"]["stage_positions_mm"]) == {
        "screen",
        "relay",
        "collimator",
        "camera",
    }

    validated = run_json(
        capsys,
        [
            "validate",
            "--bench",
            "sim",
            "--seed",
            "5",
            "--calibration",
            str(calib),
            "--mode",
            "pixelic",
            "--points",
            "300",
            "--json",
        ],
    )
    assert validated["points"] > 200 and set(validated["error_px"]) == STAT_KEYS
    assert validated["error_arcsec"]["p99"] <= validated["screen_ifov_arcsec"]

    scene = np.zeros((1200, 1920), np.uint8)
    scene[500:700, 800:1100] = 255
    cv2.imwrite(str(tmp_path / "scene.png"), scene)
    out = tmp_path / "scene_compensated.png"
    compensated = run_json(
        capsys,
        [
            "compensate",
            "--calibration",
            str(calib),
            str(tmp_path / "scene.png"),
            str(out),
            "--json",
        ],
    )
    assert (compensated["width"], compensated["height"]) == (1920, 1200)
    image = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    # the relay inverts: the compensated rectangle is displaced, not the intended one
    assert image.shape == scene.shape and 0.9 < image.sum() / scene.sum() < 1.1
    assert not np.array_equal(image, scene)


def test_bad_calibration_file_exits_with_a_message(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "retina-calibration", "format_version": 7}))
    code = main(["validate", "--bench", "sim", "--calibration", str(bad), "--json"])
    assert code == 2
    assert "format_version 7" in capsys.readouterr().err


def test_compensate_refuses_an_image_of_the_wrong_size(tmp_path, capsys):
    los = grid_los(20)
    model, _ = fit_error_model(los, SyntheticFacility().forward(los), degree=3)
    calib = Calibration(ScreenCamera(320, 200, -400.0), camera_25mm(), model).save(
        tmp_path / "c.json"
    )
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10), np.uint8))
    code = main(
        [
            "compensate",
            "--calibration",
            str(calib),
            str(tmp_path / "small.png"),
            str(tmp_path / "o.png"),
        ]
    )
    assert code == 2 and "display's resolution" in capsys.readouterr().err


def test_validate_refuses_too_few_points(tmp_path, capsys):
    los = grid_los(20)
    model, _ = fit_error_model(los, SyntheticFacility().forward(los), degree=3)
    calib = Calibration(ScreenCamera(1920, 1200, -5661.0), camera_25mm(), model).save(
        tmp_path / "c.json"
    )
    code = main(
        ["validate", "--bench", "sim", "--seed", "1", "--calibration", str(calib), "--points", "5"]
    )
    assert code == 2 and "at least 50 targets" in capsys.readouterr().err
