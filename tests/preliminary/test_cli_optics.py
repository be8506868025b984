"""`retina paraxial | feasibility | envelope`: JSON values, files, figures and bad input."""

import json

import cv2
import numpy as np
import pytest

from retina_gui.cli import main
from retina_gui.core.preliminary.feasibility import CLASS_NAMES, load_feasibility_map
from retina_gui.core.preliminary.figures import CLASS_COLOURS, DESIGN_MARKER_COLOUR, FOV_LINE_COLOUR

DESIGN = ["--relay-focal", "82.8", "--collimator-focal", "86.8"]
SMALL_GRID = ["--fr-min", "20", "--fr-max", "200", "--fc-min", "20", "--fc-max", "200", "--n", "46"]


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def colour_fraction(png_path, hex_colour, tolerance=40):
    """Fraction of the PNG's pixels within `tolerance` (per channel) of a colour."""
    image = cv2.imread(str(png_path), cv2.IMREAD_COLOR)
    assert image is not None, f"{png_path} is not a readable PNG"
    bgr = np.array([int(hex_colour[i : i + 2], 16) for i in (5, 3, 1)])
    return float(np.mean(np.all(np.abs(image.astype(int) - bgr) <= tolerance, axis=-1)))


def test_paraxial_json_matches_the_hand_numbers(capsys):
    result = run_json(capsys, "paraxial", *DESIGN, "--fov", "20", "--margin", "0")  # exact fill
    assert result["magnification"] == pytest.approx(-2.605, abs=1e-3)
    assert result["screen_to_relay_mm"] == pytest.approx(114.6, abs=0.1)
    assert result["relay_to_image_mm"] == pytest.approx(298.5, abs=0.1)
    assert result["image_to_collimator_mm"] == pytest.approx(86.8)
    assert result["screen_to_collimator_mm"] == pytest.approx(499.9, abs=0.1)
    assert result["camera_distance_mm"] == pytest.approx(102.38, abs=0.01)
    assert result["relay_ray_height_mm"] == pytest.approx(23.05, abs=0.01)
    assert result["collimator_ray_height_mm"] == pytest.approx(23.05, abs=0.01)
    assert result["lens_usage_pct"] == pytest.approx(90.76, abs=0.01)
    assert result["violations"] == []


def test_paraxial_keeps_the_tolerance_budget_as_margin_by_default(capsys):
    exact = run_json(capsys, "paraxial", *DESIGN, "--fov", "20", "--margin", "0")
    kept = run_json(capsys, "paraxial", *DESIGN, "--fov", "20")
    worst = run_json(capsys, "paraxial", *DESIGN, "--fov", "20", "--margin", "uncentred")
    m, h = -2.60514, 11.75
    # centred: 0.02 mm of centring, the corner (4:3) swung by 1.5 deg, 0.5 % of magnification
    budget = 0.02 + h / 2 * 4 / 3 * np.sin(np.radians(1.5)) + h / 2 * 0.005
    # uncentred: decentres 0.5 mm (screen, relay |1 - M| / |M|, collimator 1 / |M|), 0.5 deg
    # pointing f_c / |M| and the corner
    uncentred = 0.5 * (1 + (1 - m) / -m + 1 / -m) + np.tan(np.radians(0.5)) * 86.8 / -m
    uncentred += h / 2 * 4 / 3 * np.sin(np.radians(1.5))
    assert kept["coverage_margin_mm"] == kept["tolerance_margin_mm"] == pytest.approx(budget, 1e-5)
    assert worst["coverage_margin_mm"] == pytest.approx(uncentred, 1e-5)
    assert worst["tolerance_margin_mm"] == pytest.approx(uncentred, 1e-5)
    assert kept["sensor_coverage_under_tolerances"] == 1.0
    # the filled height h - 2 margin sets the magnification
    assert kept["magnification"] == pytest.approx(m * h / (h - 2 * budget), rel=1e-5)
    assert exact["sensor_coverage_under_tolerances"] == pytest.approx((h - 2 * budget) / h)
    half = run_json(capsys, "paraxial", *DESIGN, "--fov", "20", "--margin", "10%")
    assert half["coverage_margin_mm"] == pytest.approx(1.175)
    assert main(["paraxial", *DESIGN, "--fov", "20", "--margin", "centred"]) == 2
    assert "--margin must be 'budget', 'uncentred'" in capsys.readouterr().err
    assert main(["paraxial", *DESIGN, "--fov", "20", "--margin", "6"]) == 2
    assert "coverage margin '6' must be" in capsys.readouterr().err


def test_paraxial_lists_every_broken_constraint(capsys):
    exact = ["--margin", "0"]  # the paper's exact-fill layouts
    half_inch = run_json(
        capsys, "paraxial", *DESIGN, "--fov", "20", "--collimator-radius", "12.7", *exact
    )
    assert half_inch["violations"] == ["vignetting"]
    assert half_inch["lens_usage_pct"] > 100
    cramped = run_json(
        capsys,
        "paraxial",
        "--relay-focal",
        "50",
        "--collimator-focal",
        "50",
        "--fov",
        "22",
        "--pupil",
        "40",
        *exact,
    )
    assert cramped["violations"] == ["gap_screen_relay", "vignetting"]
    long_rail = run_json(
        capsys,
        "paraxial",
        "--relay-focal",
        "200",
        "--collimator-focal",
        "86.8",
        "--fov",
        "4",
        "--rail-max",
        "900",
        *exact,
    )
    assert long_rail["violations"] == ["length"]


def test_paraxial_prints_readable_lines_without_json(capsys):
    assert main(["paraxial", *DESIGN, "--fov", "20", "--margin", "0"]) == 0
    out = capsys.readouterr().out
    assert "screen_to_collimator_mm: 499.889" in out
    assert "violations: []" in out


def test_feasibility_writes_the_map_and_its_figure(capsys, tmp_path):
    out, png = tmp_path / "map.npz", tmp_path / "map.png"
    result = run_json(
        capsys,
        "feasibility",
        *SMALL_GRID,
        "--out",
        str(out),
        "--png",
        str(png),
        "--design",
        "82.8,86.8",
    )
    assert result["design_class"] == "feasible"
    assert sum(result["counts"].values()) == 46 * 46
    assert set(result["counts"]) == set(CLASS_NAMES)
    with np.load(out, allow_pickle=False) as data:
        assert data["fr"].shape == (46,) and data["fc"].shape == (46,)
        assert data["classes"].shape == (46, 46)
        assert int(data["format_version"]) == 1
        assert float(data["collimator_radius_mm"]) == 25.4
    assert load_feasibility_map(out).counts() == result["counts"]
    for name, colour in CLASS_COLOURS.items():
        if name != "feasible":
            assert colour_fraction(png, colour) > 0.005, f"{name} colour missing from the map"
    assert colour_fraction(png, DESIGN_MARKER_COLOUR, tolerance=20) > 0.0002  # the design star


def test_feasibility_area_shrinks_with_a_half_inch_collimator(capsys, tmp_path):
    one = run_json(capsys, "feasibility", *SMALL_GRID, "--out", str(tmp_path / "a.npz"))
    half = run_json(
        capsys,
        "feasibility",
        *SMALL_GRID,
        "--collimator-radius",
        "12.7",
        "--design",
        "82.8,86.8",
        "--out",
        str(tmp_path / "b.npz"),
    )
    assert 0 < half["counts"]["feasible"] < one["counts"]["feasible"]
    assert half["design_class"] == "vignetting"


def test_envelope_writes_the_envelope_and_its_figure(capsys, tmp_path):
    out, png = tmp_path / "envelope.npz", tmp_path / "envelope.png"
    result = run_json(
        capsys,
        "envelope",
        *DESIGN,
        "--focal-n",
        "39",
        "--diag-n",
        "37",
        "--out",
        str(out),
        "--png",
        str(png),
    )
    assert sum(result["counts"].values()) == 39 * 37
    low, high = result["served_fov_deg"]
    assert low < 4.0 and 22.0 < high < 40.0
    assert result["served_lens_usage_pct"][1] <= 100.0
    ranges = result["sensor_focal_ranges_mm"]
    assert ranges['1"'] is None  # a 1" sensor at F/2.8 always vignettes on 1" lenses
    short, long = ranges['1/1.8"']
    assert short <= 25.0 <= long  # the paper's 25 mm objective on a 1/1.8" sensor fits
    with np.load(out, allow_pickle=False) as data:
        assert data["classes"].shape == (39, 37)
        assert data["fov_deg"][0, -1] == pytest.approx(2 * np.degrees(np.arctan(20 / 10)))
    assert colour_fraction(png, FOV_LINE_COLOUR) > 0.001  # the purple FoV iso-lines


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["paraxial", "--relay-focal", "-82.8", "--collimator-focal", "86.8", "--fov", "20"],
            "relay focal length must be a finite positive",
        ),
        (["paraxial", *DESIGN, "--fov", "0"], "between 0 and 180"),
        (["paraxial", *DESIGN, "--fov", "180"], "between 0 and 180"),
        (["paraxial", *DESIGN, "--fov", "20", "--pupil", "-1"], "pupil_mm"),
        (["feasibility", "--n", "1", "--out", "x.npz"], "at least 2 samples"),
        (["feasibility", "--design", "82.8;86.8", "--out", "x.npz"], "--design takes FR,FC"),
        (["feasibility", "--fov-min", "30", "--fov-max", "10", "--out", "x.npz"], "fov_min"),
        (["envelope", *DESIGN, "--fnum", "-2", "--out", "x.npz"], "f-number"),
    ],
)
def test_bad_arguments_exit_2_with_a_readable_message(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert message in captured.err
    assert captured.err.startswith(f"retina {argv[0]}: ")
    assert "Traceback" not in captured.err
    assert not (tmp_path / "x.npz").exists()


def test_human_output_rounds_the_numbers_in_lists_too(capsys, tmp_path):
    argv = ["envelope", "--relay-focal", "82.8", "--collimator-focal", "86.8"]
    assert main([*argv, "--out", str(tmp_path / "envelope.npz")]) == 0
    out = capsys.readouterr().out
    line = next(line for line in out.splitlines() if line.startswith("served_fov_deg:"))
    low, high = (float(v) for v in line.split("[")[1].rstrip("]").split(","))
    assert line == f"served_fov_deg: [{low:.6g}, {high:.6g}]" and len(line) < 40
