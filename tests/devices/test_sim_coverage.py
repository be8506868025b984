"""The twin's sensor coverage and its nominal truth, graded with hardware.sim.truth: a design that
keeps the uncentred mounting tolerance budget as margin ("uncentred") sees the screen on the
whole sensor on every seed, the paper's exact fill does not (centring: tests/test_centring.py);
the nominal paraxial twin (no hidden errors) maps the screen as the paraxial design does (the
traced twin's nominal map: test_sim_traced)."""

import csv
import json
from contextlib import closing

import cv2
import numpy as np
import pytest
from exact_fill import exact_fill_profile, uncentred_profile

from hardware.base import ProfileError
from hardware.coverage import MOUNTING, margin_mm, sensor_grid, tolerance_margin_mm
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.cli import main
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.design.configuration import evaluate
from retina_gui.ui.common.bench_design import bench_config


def border_px(width: int, height: int) -> np.ndarray:
    grid = sensor_grid(width, height, step=4)
    x, y = grid.T
    return grid[(x == 0) | (y == 0) | (x == width - 1) | (y == height - 1)]


def spare_mm(bench) -> float:
    """How far inside the screen's edges the sensor's border pixels look, at the worst one
    (mm; negative: that pixel sees past the screen)."""
    d, camera = bench.display, bench.camera
    xy = truth.camera_to_screen(bench, border_px(camera.width, camera.height))
    inside = np.minimum(xy + 0.5, np.array([d.width, d.height]) - 0.5 - xy)
    return float(inside.min() * d.pixel_pitch_mm)


def test_every_seed_of_the_budget_twin_sees_the_screen_on_the_whole_sensor(tmp_path):
    spares, profile = [], str(uncentred_profile(tmp_path))
    for seed in range(1, 21):
        with closing(load_bench(profile, seed=seed)) as bench:
            spares.append(spare_mm(bench))
            margin = bench.settings["coverage_margin_mm"]
    assert min(spares) > 0.5  # the worst seed keeps half a millimetre of screen beyond the sensor
    # the margin is the budget's worst case: screen, relay and collimator decentres, the camera's
    # pointing and the corner swung by the screen's rotation and the camera's roll
    f_c, h = 86.8, 1200 * 0.0096
    m = -2 * f_c / h * 1536 * 0.00345 / 50.0
    d, tilt = MOUNTING.decentre_mm, np.radians(MOUNTING.tilt_deg)
    rotation = np.radians(MOUNTING.screen_rotation_deg) + tilt
    expected = d + d * (1 - m) / -m + d / -m + np.tan(tilt) * f_c / -m
    expected += h / 2 * 4 / 3 * np.sin(rotation)
    assert margin == pytest.approx(expected, rel=1e-12) == pytest.approx(2.3015, abs=1e-4)


@pytest.mark.parametrize("seed", [2, 3])
def test_the_exact_fill_misses_sensor_rows_that_the_budget_covers(tmp_path, seed):
    with closing(load_bench(str(exact_fill_profile(tmp_path)), seed=seed)) as bench:
        assert bench.settings["coverage_margin_mm"] == 0.0
        missed = -spare_mm(bench)
    exact = -2 * 86.8 / 11.52 * 1536 * 0.00345 / 50.0  # the magnification of the exact fill
    budget = tolerance_margin_mm(86.8, exact, 11.52, 4 / 3, centred=False)
    assert 1.5 < missed < budget  # seeds 2 and 3 miss the most of seeds 1-20 (1.66, 1.67 mm)


def test_a_margin_is_mm_or_a_share_of_the_short_side_and_a_bad_one_names_the_key(tmp_path):
    assert margin_mm("5%", 11.52) == pytest.approx(0.576) and margin_mm(1.25, 11.52) == 1.25
    path = exact_fill_profile(tmp_path)
    text = path.read_text().replace("coverage_margin_mm = 0.0", 'coverage_margin_mm = "5%"')
    path.write_text(text)
    with closing(load_bench(str(path), seed=1)) as bench:
        assert bench.settings["coverage_margin_mm"] == pytest.approx(0.576)
    for bad, problem in (("-1.0", "coverage_margin_mm"), ('"60%"', "coverage_margin_mm")):
        path.write_text(text.replace('"5%"', bad))
        with pytest.raises(ProfileError, match=problem):
            load_bench(str(path), seed=1)
    path.write_text(text.replace('"5%"', "6.0"))  # more than half the screen's short side
    with pytest.raises(ProfileError, match="coverage margin 6.0 must be"):
        load_bench(str(path), seed=1)


@pytest.mark.parametrize("profile", ["sim-paraxial", "sim-single-lens"])
def test_the_nominal_twin_maps_the_screen_as_the_paraxial_design(profile):
    with closing(load_bench(profile, nominal=True)) as bench:
        rng = np.random.default_rng(3)
        screen = rng.uniform([0, 0], [1919, 1199], (200, 2))
        mapped = truth.screen_to_camera(bench, screen)
        centre = truth.screen_to_camera(bench, np.array([[959.5, 599.5], [960.5, 599.5]]))
        nominal = screen_camera_for_bench(bench)  # K_s of the design's magnification
        report = evaluate(bench_config(bench))
        intrinsics = bench.camera.intrinsics
        hidden = truth.hidden_errors(bench)
    assert set(hidden["placement_mm"].values()) == {0.0} and hidden["screen_rotation_deg"] == 0
    for key in ("screen_decentre_mm", "relay_decentre_mm", "camera_rotation_deg", "ripple_"
                "amplitudes_arcsec", "distortion_k1_k2_p1_p2", "intrinsics_residual"):  # fmt: skip
        assert not np.any(hidden[key]), key
    los = nominal.los(screen)
    expected, _ = cv2.projectPoints(
        np.column_stack([los, np.ones(len(los))]), np.zeros(3), np.zeros(3),
        intrinsics.camera_matrix, intrinsics.dist_coeffs,
    )  # fmt: skip
    assert np.abs(mapped - expected.reshape(-1, 2)).max() < 1e-6
    # the screen centre lands on the principal point; one screen pixel spans |M| p_s / f_c
    assert np.abs(centre[0] - intrinsics.camera_matrix[:2, 2]).max() < 1e-9
    m = 1.0 if report.relay is None else abs(report.magnification)
    step = abs(centre[1, 0] - centre[0, 0])
    f_c = bench.optics.collimator.focal_mm
    assert step == pytest.approx(intrinsics.camera_matrix[0, 0] * m * 0.0096 / f_c, rel=1e-6)


def test_retina_sim_truth_nominal_writes_the_error_free_map(capsys, tmp_path):
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    src.write_text("x,y\n959.5,599.5\n0,0\n1919,1199\n")
    code = main(["sim", "truth", "--nominal", "--points", str(src), "--out", str(out), "--json"])
    reported = json.loads(capsys.readouterr().out)
    assert code == 0 and reported["nominal"] is True and reported["seed"] is None
    with out.open() as handle:
        written = np.array([[float(r["x"]), float(r["y"])] for r in csv.DictReader(handle)])
    with closing(load_bench("sim", nominal=True)) as bench:
        expected = truth.screen_to_camera(bench, np.array([[959.5, 599.5], [0, 0], [1919, 1199]]))
    assert np.abs(written - expected).max() < 1e-5
    assert np.allclose(written[0], [1023.5, 767.5])  # the error-free centre: the principal point
    code = main(["sim", "truth", "--nominal", "--seed", "1", "--points", str(src), "--out", "o"])
    assert code == 2 and "not allowed with" in capsys.readouterr().err
    with pytest.raises(ProfileError, match="only a simulated bench"):
        load_bench("lab-example", nominal=True)


def test_the_design_evaluation_reports_the_coverage_and_agrees_with_the_twin(tmp_path):
    with closing(load_bench(str(uncentred_profile(tmp_path)), seed=1)) as bench:
        config = bench_config(bench)
        twin = bench.settings["paraxial_targets_mm"]
    report = evaluate(config)
    for role, target in report.stage_targets_mm.items():
        # the camera pupil's least-vignetting distance is a bounded fit on either side
        assert target + twin["screen"] == pytest.approx(
            twin[role], abs=1e-4 if role == "camera" else 1e-9
        )
    assert report.coverage == 1.0 and report.coverage_under_tolerances == 1.0
    assert report.coverage_margin_mm == pytest.approx(2.3015, 1e-4)  # the uncentred worst case
    assert report.tolerance_margin_mm == pytest.approx(0.2498, abs=1e-4)  # what centring leaves
    exact = evaluate(config.__class__(**{**config.__dict__, "coverage_margin_mm": 0.0}))
    h, b = 11.52, exact.tolerance_margin_mm
    # the sensor's short side sees the screen's; its long side 4:3 of it, inside 18.43 mm
    expected = (h - 2 * b) / h * min(1.0, (1920 * 0.0096 - 2 * b) / (h * 4 / 3))
    assert exact.coverage == 1.0 and exact.coverage_under_tolerances == pytest.approx(expected)
    assert exact.coverage_under_tolerances < 0.96  # centred, the exact fill still loses 4 %
    assert f"{100 * expected:.1f} % under the mounting tolerance budget" in exact.coverage_text()
