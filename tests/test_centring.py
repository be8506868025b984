"""Centring the screen's image on the sensor (retina_gui.core.centring), graded with the twin's
truth: the screen mount moves the image as the twin says, the workbench's centring covers the
whole sensor on every seed 1-20 of `sim` at its default margin (the centred budget), its
measured spare agrees with the truth's, and a bench it cannot centre says why."""

import json
from contextlib import closing

import numpy as np
import pytest

from hardware.base import HardwareError
from hardware.config import resource_file
from hardware.coverage import MOUNTING, tolerance_margin_mm
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.cli import main
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.centring import centre_screen, sensor_border_px
from retina_gui.core.errors import RetinaError

DOTS_EXPOSURE_US = 1300.0  # the centring dots' auto exposure on the twin (any seed, to 10 %)


def true_spare_mm(bench) -> float:
    """How far inside the screen's edges the sensor's border pixels look at the worst one (mm;
    negative: past the edge), from the twin's truth."""
    d, camera = bench.display, bench.camera
    xy = truth.camera_to_screen(bench, sensor_border_px(camera.width, camera.height, step=4))
    inside = np.minimum(xy + 0.5, np.array([d.width, d.height]) - 0.5 - xy)
    return float(inside.min() * d.pixel_pitch_mm)


def test_the_screen_mount_slides_the_screen_under_the_camera():
    with closing(load_bench("sim", seed=4)) as bench:
        centre = np.array([[bench.camera.width / 2, bench.camera.height / 2]])
        before = truth.camera_to_screen(bench, centre)[0]
        for stage, delta in (("screen_x", 0.5), ("screen_y", -1.0)):
            bench.stages[stage].move_by(delta)
            bench.stages[stage].wait()
        seen = (truth.camera_to_screen(bench, centre)[0] - before) * bench.display.pixel_pitch_mm
    # the camera sees the screen point that was 0.5 mm left and 1 mm below (the screen's
    # rotation, under a degree, turns the move by under 0.02 mm)
    assert seen == pytest.approx([-0.5, 1.0], abs=0.02)


def test_the_default_margin_is_what_centring_leaves_under_the_budget():
    with closing(load_bench("sim", seed=1)) as bench:
        margin = bench.settings["coverage_margin_mm"]
    h, aspect, t = 1200 * 0.0096, 2048 / 1536, MOUNTING
    corner = h / 2 * aspect * np.sin(np.radians(t.screen_rotation_deg + t.tilt_deg))
    expected = t.centring_mm + corner + h / 2 * t.magnification_pct / 100
    assert margin == pytest.approx(expected, rel=1e-12) == pytest.approx(0.2499, abs=1e-4)
    uncentred = tolerance_margin_mm(86.8, -1.6, h, aspect, centred=False)
    assert uncentred > 8 * margin  # decentres and pointing dominate the uncentred budget


def test_centring_covers_the_whole_sensor_on_every_seed():
    before, after, measured, settle_s = [], [], [], None
    for seed in range(1, 21):
        with closing(load_bench("sim", seed=seed)) as bench:
            # the display's timing is the profile's, not the seed's: measured once; the dots'
            # exposure (1311 us on seed 1) saves the first measurement's exposure steps
            bench.settle_s = settle_s = settle_s or bench.settle_time()
            bench.camera.set_exposure(DOTS_EXPOSURE_US)
            before.append(true_spare_mm(bench))
            steps = centre_screen(bench, screen_camera_for_bench(bench))
            after.append(true_spare_mm(bench))
            measured.append(steps[-1].spare_mm)
            assert len(steps) <= 3 and steps[-1].move_norm_mm <= 0.02
    assert sum(s < 0 for s in before) >= 12  # uncentred, most seeds see past the screen's edge
    assert min(before) < -1.2
    assert min(after) > 0.1  # centred, every seed sees the screen 0.1 mm inside its edges
    # the measured spare (the dots' fit carried to the border) is the truth's to a screen pixel
    assert np.array(measured) == pytest.approx(np.array(after), abs=0.0096)


def test_a_mount_too_short_for_the_move_moves_neither_axis(tmp_path):
    path = tmp_path / "sim-short-mount.toml"
    source = resource_file("benches", "sim").read_text(encoding="utf-8")
    short = '[stages.screen_y]\ndriver = "sim"\nlimits_mm = [-0.5, 0.5]\n'
    path.write_text(source.replace('[stages.screen_y]\ndriver = "sim"\n', short))
    with closing(load_bench(str(path), seed=2)) as bench:  # seed 2 needs screen_y at +1.43 mm
        with pytest.raises(HardwareError, match=r"screen_y at \+1\.4\d\d mm, outside its soft"):
            centre_screen(bench, screen_camera_for_bench(bench))
        assert [bench.stages[r].position_mm for r in ("screen_x", "screen_y")] == [0.0, 0.0]


def test_a_bench_without_a_screen_mount_is_told_how_to_centre(capsys):
    with (
        closing(load_bench("sim-paraxial", seed=1)) as bench,
        pytest.raises(RetinaError, match=r"no screen_x and screen_y stage.*\[stages.screen_x\]"),
    ):
        centre_screen(bench, screen_camera_for_bench(bench))
    assert main(["bench", "centre", "--bench", "sim-paraxial"]) == 2
    assert "add the screen mount's lateral axes" in capsys.readouterr().err


def test_the_cli_centres_the_screen_and_writes_the_profile_that_stays_centred(capsys, tmp_path):
    out = tmp_path / "sim-centred.toml"
    assert main(["bench", "centre", "--seed", "3", "--write-profile", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["centred"] and report["spare_before_mm"] < -1.2 < 0.1 < report["spare_mm"]
    assert report["mount_mm"]["screen_y"] == pytest.approx(1.43, abs=0.03)
    assert report["profile_written"] == str(out) and "position_mm" in report["advice"]
    with closing(load_bench(str(out))) as bench:  # the seed is pinned with the positions
        assert bench.settings["seed"] == 3 and true_spare_mm(bench) > 0.1
        mount = [bench.stages[role].position_mm for role in ("screen_x", "screen_y")]
    assert mount == pytest.approx(list(report["mount_mm"].values()), abs=1e-4)
    assert main(["bench", "centre", "--write-profile", str(tmp_path / "x.json")]) == 2
    assert "must end in .toml" in capsys.readouterr().err
