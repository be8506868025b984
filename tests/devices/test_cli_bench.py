"""`retina bench selftest|list` and `retina sim truth`."""

import csv
import json

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_selftest_on_the_simulated_bench(capsys):
    code, out, _ = run(capsys, "bench", "selftest", "--bench", "sim", "--seed", "2", "--json")
    report = json.loads(out)
    assert code == 0 and report["ok"] is True
    assert set(report["devices"]) == {
        "display",
        "camera",
        "probe",
        "stage.screen",
        "stage.relay",
        "stage.collimator",
        "stage.camera",
        "stage.screen_x",
        "stage.screen_y",
        "radiometer",
    }
    assert report["devices"]["camera"]["resolution"] == [2048, 1536]
    assert report["devices"]["camera"]["streamed_frames"] >= 2
    assert report["devices"]["probe"]["celsius"] == 22.0
    meter = report["devices"]["radiometer"]  # the display is dark: the meter's dark offset
    assert meter["ok"] and 1e-9 <= meter["watts"] <= 5e-9 and meter["wavelength_nm"] == 550.0


def test_bench_radiometer_reads_a_pixel_at_the_pupil(capsys):
    argv = ["bench", "radiometer", "--bench", "sim", "--seed", "1", "--wavelength", "550"]
    code, out, _ = run(capsys, *argv, "--json")
    report = json.loads(out)
    assert code == 0 and report["radiometer"] == "simulated power meter"
    assert report["patch"] == {"side_px": 200, "dn": 255, "brightness": 1.0}
    assert report["aperture_mm"] == pytest.approx(25.0 / 2.8)
    # the twin: 14 e-/us a pixel at 550 nm, QE 0.6, through the 8.93 mm pupil: 1.35e-7 W/m^2
    assert report["w_m2_per_pixel"] == pytest.approx(1.346e-7, rel=0.01)
    assert report["v0_display_flux"] == pytest.approx(3.19e-9 / 1.346e-7, rel=0.01)


def test_selftest_reports_each_absent_device(capsys, qapp):
    code, out, _ = run(capsys, "bench", "selftest", "--bench", "lab-example", "--json")
    report = json.loads(out)
    assert code == 1 and report["ok"] is False  # a failed check fails the command
    devices = report["devices"]
    assert "no screen 1" in devices["display"]["error"]
    assert "27000001" in devices["stage.relay"]["error"]
    assert "operator" in devices["stage.screen"]["error"]
    assert "could not open" in devices["camera"]["error"]
    assert "/dev/ttyACM0" in devices["probe"]["error"]


def test_selftest_of_a_malformed_profile(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("format_version = 1\nname = 'x'\n")
    code, out, _ = run(capsys, "bench", "selftest", "--bench", str(bad), "--json")
    report = json.loads(out)
    assert code == 1 and report["ok"] is False and "[optics] is missing" in report["error"]


def test_selftest_of_an_unknown_profile_exits_non_zero(capsys):
    code, out, _ = run(capsys, "bench", "selftest", "--bench", "simm")
    assert code == 1 and "ok: False" in out and "simm" in out


def test_bench_list(capsys):
    code, out, _ = run(capsys, "bench", "list", "--json")
    listing = json.loads(out)
    assert {"sim", "sim-50mm", "sim-single-lens", "lab-example"} <= set(listing["profiles"])
    assert listing["usb_devices"] == []  # nothing plugged in here, and no error


def test_sim_truth_writes_true_camera_pixels(capsys, tmp_path):
    points = np.array([[959.5, 599.5], [100.0, 50.0], [1800.25, 1100.75]])
    src, out_csv = tmp_path / "in.csv", tmp_path / "out.csv"
    src.write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in points))
    code, out, _ = run(
        capsys, "sim", "truth", "--bench", "sim", "--seed", "4", "--points", str(src),
        "--out", str(out_csv), "--json",
    )  # fmt: skip
    assert code == 0 and json.loads(out)["points"] == 3
    with out_csv.open() as handle:
        rows = list(csv.DictReader(handle))
    written = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    expected = truth.screen_to_camera(load_bench("sim", seed=4), points)
    assert np.abs(written - expected).max() < 1e-5


@pytest.mark.parametrize("content", ["a,b\n1,2\n", "x,y\n1,zz\n", ""])
def test_sim_truth_refuses_bad_csv(capsys, tmp_path, content):
    src = tmp_path / "in.csv"
    src.write_text(content)
    code, _, err = run(
        capsys, "sim", "truth", "--seed", "1", "--points", str(src), "--out", str(tmp_path / "o")
    )
    assert code == 2 and ("x,y" in err or "numbers" in err)


def test_bench_check_reads_a_real_profile_without_devices(capsys):
    code, out, _ = run(capsys, "bench", "check", "--bench", "lab-example", "--json")
    summary = json.loads(out)
    assert code == 0 and summary["name"] == "lab-example"
    assert summary["drivers"]["stage.relay"] == "apt" and summary["drivers"]["display"] == "qt"
    code, _, err = run(capsys, "bench", "check", "--bench", "nonesuch")
    assert code == 2 and "no bench profile named 'nonesuch'" in err


def test_a_qt_display_without_a_display_server_is_a_clear_device_error(tmp_path):
    """Over SSH (no DISPLAY, no platform chosen) the lab profile's self-test reports the display
    and still exercises the other devices: no abort from Qt's xcb plugin."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("QT_QPA_PLATFORM", None)
    env["HOME"] = str(tmp_path)
    code = "import sys; from retina_gui.cli import main; sys.exit(main(sys.argv[1:]))"
    command = [sys.executable, "-c", code, "bench", "selftest"]
    result = subprocess.run(
        [*command, "--bench", "lab-example", "--json"], env=env, capture_output=True, text=True
    )
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout)
    assert "no display server" in report["devices"]["display"]["error"]
    assert "DISPLAY=:0" in report["devices"]["display"]["error"]
    assert "could not open" in report["devices"]["camera"]["error"]  # still tried


def test_a_screenshot_renders_offscreen_by_itself(tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("QT_QPA_PLATFORM", None)
    env["XDG_CONFIG_HOME"], env["XDG_DATA_HOME"] = str(tmp_path / "c"), str(tmp_path / "d")
    png = tmp_path / "shot.png"
    code = "import sys; from retina_gui.ui.app import main; sys.exit(main(sys.argv[1:]))"
    result = subprocess.run(
        [sys.executable, "-c", code, "--screenshot", str(png), "--panel", "feasibility"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
