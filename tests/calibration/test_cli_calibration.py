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

from .synthetic import SyntheticFacility, camera_25mm, drifting_sim_profile, grid_los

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
        "screen_x",
        "screen_y",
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


def test_drift_recovers_the_thermal_slope_of_a_drifting_sim_bench(tmp_path, capsys):
    from hardware.sim import truth
    from retina_gui.core.calibration.pipeline import calibrate_bench

    path = drifting_sim_profile(tmp_path)
    bench = load_bench(str(path), seed=8)
    try:
        calib = calibrate_bench(bench, profile=str(path)).calibration.save(tmp_path / "calib.json")
        true_slope = np.asarray(truth.hidden_errors(bench)["thermal_arcsec_per_c"])
    finally:
        bench.close()
    out = tmp_path / "drift.json"
    result = run_json(
        capsys,
        [
            "drift",
            "--bench",
            str(path),
            "--seed",
            "8",
            "--calibration",
            str(calib),
            "--samples",
            "7",
            "--interval-s",
            "14400",
            "--points",
            "150",
            "--out",
            str(out),
            "--json",
        ],
    )
    samples = result["samples"]
    assert len(samples) == 7
    # simulated time advanced 4 h per sample (plus the exposures): a day of drift in no real time
    expected_s = [4 * 3600.0 * i for i in range(7)]
    assert [s["time_s"] for s in samples] == pytest.approx(expected_s, abs=5.0)
    assert np.ptp([s["temperature_c"] for s in samples]) > 1.0
    assert all(len(s["mean_arcsec"]) == 2 and len(s["std_arcsec"]) == 2 for s in samples)
    assert np.allclose(result["slope_arcsec_per_c"], true_slope, atol=0.4)
    # each sample is one frame with 0.6" RMS LoS jitter per axis: 7 of them fix the offset to ~0.25"
    assert np.linalg.norm(result["offset_at_calibration_arcsec"]) < 0.8
    assert -1.0 <= result["derivative_correlation"] <= 1.0
    saved = json.loads(out.read_text())
    assert saved["kind"] == "retina-drift" and saved["format_version"] == 1
    assert saved["slope_arcsec_per_c"] == result["slope_arcsec_per_c"]


def test_drift_refuses_too_few_samples(tmp_path, capsys):
    code = main(
        ["drift", "--calibration", str(tmp_path / "c.json"), "--samples", "2", "--interval-s", "1"]
    )
    assert code == 2 and "at least 3 samples" in capsys.readouterr().err


def test_drift_waits_in_real_time_on_hardware_and_in_simulated_time_on_the_twin():
    import threading
    import time

    from hardware.base import Bench, OperationCancelledError
    from retina_gui.core.compensation.thermal import bench_wait

    hardware = Bench("lab", None, object(), {}, None, None)  # the wall clock, as a real bench
    started = time.monotonic()
    bench_wait(hardware)(0.05)
    assert time.monotonic() - started >= 0.05
    cancel = threading.Event()
    started = time.monotonic()
    threading.Timer(0.05, cancel.set).start()
    with pytest.raises(OperationCancelledError):  # a Stop ends the wait, not the next sample
        bench_wait(hardware, cancel)(3600.0)
    assert time.monotonic() - started < 5.0
    bench = load_bench("sim", seed=1)
    try:
        wait = bench_wait(bench)
        before = bench.probe.read().timestamp
        wait(3600.0)
        assert bench.probe.read().timestamp - before == pytest.approx(3600.0, abs=1.0)
    finally:
        bench.close()


def test_drift_refuses_a_calibration_without_temperature_before_opening_the_bench(
    tmp_path, capsys, monkeypatch
):
    import retina_gui.cli.calibration as cli_calibration

    los = grid_los(20)
    model, _ = fit_error_model(los, SyntheticFacility().forward(los), degree=3)
    calib = Calibration(ScreenCamera(1920, 1200, -5661.0), camera_25mm(), model).save(
        tmp_path / "c.json"
    )
    opened = []
    monkeypatch.setattr(cli_calibration, "load_bench", lambda *a, **k: opened.append(a))
    code = main(
        ["drift", "--bench", "sim", "--calibration", str(calib), "--samples", "3"]
        + ["--interval-s", "60"]
    )
    assert code == 2 and "records no temperature_c" in capsys.readouterr().err
    assert opened == []  # refused before any monitoring started


@pytest.mark.parametrize("degree", ["12", "0"])
def test_calibrate_refuses_a_degree_the_wizard_does_not_offer_before_acquiring(
    degree, tmp_path, capsys, monkeypatch
):
    import retina_gui.core.calibration.pipeline as pipeline

    def never(*args, **kwargs):
        raise AssertionError("the acquisition started")

    monkeypatch.setattr(pipeline, "acquire", never)
    argv = ["calibrate", "--out", str(tmp_path / "c.json"), "--degree", degree]
    assert main(argv) == 2
    assert "polynomial degree must be an integer from 1 to 7" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


def test_compensate_checks_the_calibration_against_the_bench_it_is_for(tmp_path, capsys):
    from retina_gui.core.calibration.pipeline import calibrate_bench

    bench = load_bench("sim", seed=2)
    try:
        calibration = calibrate_bench(bench, "sim").calibration.save(tmp_path / "c.json")
        image = np.zeros((bench.display.height, bench.display.width), np.uint8)
    finally:
        bench.close()
    cv2.circle(image, (960, 600), 100, 200, -1)
    cv2.imwrite(str(tmp_path / "in.png"), image)
    argv = ["compensate", "--calibration", str(calibration), str(tmp_path / "in.png")]
    argv += [str(tmp_path / "out.png"), "--json"]
    assert main([*argv, "--bench", "sim-50mm"]) == 2  # another camera: refused, nothing written
    assert "another bench" in capsys.readouterr().err and not (tmp_path / "out.png").exists()
    assert main([*argv, "--bench", "sim", "--seed", "3"]) == 0  # another seed: warned
    out, err = capsys.readouterr()
    assert "simulated bench seed 2 then, 3 now" in err and json.loads(out)["warnings"]
    assert main([*argv, "--bench", "sim", "--seed", "2"]) == 0  # its own bench: silent
    out, err = capsys.readouterr()
    assert json.loads(out)["warnings"] == [] and "warning" not in err


def test_calibrate_without_a_session_keeps_its_captures_where_it_says(
    tmp_path, capsys, monkeypatch
):
    from retina_gui.core.calibration.calibration_file import load_calibration

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    out = tmp_path / "c.json"
    assert main(["calibrate", "--seed", "2", "--out", str(out), "--json"]) == 0
    err = capsys.readouterr().err
    (session,) = (tmp_path / "data" / "RETINA" / "workbench" / "calibration-sessions").iterdir()
    assert session.name.startswith("sim-seed2-")
    assert f"captures go to {session}; if interrupted, run again with --session {session}" in err
    assert len(list(session.glob("*.npz"))) == load_calibration(out).metadata["patterns"]


def test_an_interrupted_drift_run_keeps_its_samples_and_holds_its_output(
    tmp_path, capsys, monkeypatch
):
    import retina_gui.core.compensation.thermal as thermal
    from hardware.base import DeviceLostError
    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.storage.lock import file_lock

    path = drifting_sim_profile(tmp_path)
    bench = load_bench(str(path), seed=8)
    try:
        calib = calibrate_bench(bench, profile=str(path)).calibration.save(tmp_path / "calib.json")
    finally:
        bench.close()
    out = tmp_path / "drift.json"
    args = ["drift", "--bench", str(path), "--seed", "8", "--calibration", str(calib)]
    args += ["--samples", "5", "--interval-s", "3600", "--points", "100", "--out", str(out)]
    validate, calls = thermal.validate_bench, []

    def lost_at_the_fourth(*a, **k):
        calls.append(1)
        if len(calls) == 4:
            raise DeviceLostError("simulated camera unplugged")
        return validate(*a, **k)

    monkeypatch.setattr(thermal, "validate_bench", lost_at_the_fourth)
    assert main(args) == 2
    assert "unplugged" in capsys.readouterr().err
    kept = json.loads(out.read_text())  # the three samples taken are on disk
    assert kept["complete"] is False and len(kept["samples"]) == 3
    monkeypatch.undo()
    with file_lock(out, "another drift run"):
        assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is in use by another drift run" in err
    assert json.loads(out.read_text()) == kept  # untouched
