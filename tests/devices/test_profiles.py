"""Bench profiles and camera presets: shipped ones load, malformed ones say what to fix."""

from pathlib import Path

import numpy as np
import pytest

from hardware.base import (
    CENTRING_ROLES,
    STAGE_ROLES,
    Bench,
    DeviceNotFoundError,
    FrameFormatError,
    HardwareError,
    ProfileError,
    SettingError,
)
from hardware.config import shipped_names
from hardware.presets import load_camera_preset
from hardware.profile import load_bench, parse_profile
from hardware.sim import sim_clock, truth

SIM = Path(load_bench("sim", seed=0).profile_path).read_text()


def write(tmp_path, text, name="bench.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("profile", ["sim", "sim-50mm", "sim-single-lens"])
def test_shipped_simulated_profiles_open(profile):
    bench = load_bench(profile, seed=3)
    assert isinstance(bench, Bench)
    single = profile == "sim-single-lens"
    roles = set(STAGE_ROLES) - ({"relay"} if single else set())
    mount = set() if single else set(CENTRING_ROLES)  # the traced twins' screen mount
    assert set(bench.stages) == roles | mount
    assert bench.settings["simulated"] and bench.settings["seed"] == 3
    targets = bench.settings["paraxial_targets_mm"]
    for role in roles:
        assert bench.stages[role].position_mm == pytest.approx(targets[role])
    for role in mount:  # where the hidden decentres leave it, within the mount's travel
        assert bench.stages[role].position_mm == 0.0
        assert bench.stages[role].limits_mm == (-3.0, 3.0)
    assert (bench.optics.relay is None) == (profile == "sim-single-lens")
    bench.close()
    with pytest.raises(HardwareError, match="closed"):
        bench.camera.grab()


def test_sim_profile_is_the_twin_of_the_shipped_design():
    bench = load_bench("sim", seed=0)
    optics = bench.optics
    assert optics.design == "retina-final" and optics.camera_preset == "cam-25mm"
    assert optics.relay.parts == ("AC508-250-A:R", "AC508-300-A", "AC508-500-A")
    assert optics.collimator.parts == ("AC508-150-A:R", "AC508-180-A")
    # the design's equivalent lenses (the design search recorded 111.942 and 87.831 mm)
    assert optics.relay.focal_mm == pytest.approx(111.942, abs=1e-3)
    assert optics.collimator.focal_mm == pytest.approx(87.831, abs=1e-3)
    assert load_bench("sim-50mm", seed=0).optics.camera_preset == "cam-50mm"


def test_sim_paraxial_profile_is_the_papers_final_design():
    bench = load_bench("sim-paraxial", seed=0)
    assert bench.optics.design is None
    assert bench.optics.relay.focal_mm == 82.8 and bench.optics.collimator.focal_mm == 86.8
    assert bench.optics.collimator.radius_mm == 25.4
    assert len(bench.optics.relay.parts) == 3 and len(bench.optics.collimator.parts) == 2
    assert bench.optics.camera_preset == "cam-25mm"
    # the FoV across the sensor's short side: 2 atan(1536 * 3.45 um / 2 / 25 mm)
    assert bench.optics.design_fov_deg == pytest.approx(12.0997, abs=1e-3)
    t = bench.settings["paraxial_targets_mm"]
    m = -2 * 86.8 / 11.52 * 0.0529992 / 0.5  # -2 (f_c/h_s) tan(FoV/2)
    assert t["relay"] - t["screen"] == pytest.approx(82.8 * (1 - 1 / m), rel=1e-3)
    assert t["collimator"] - t["relay"] == pytest.approx(82.8 * (1 - m) + 86.8, rel=1e-3)


def test_camera_presets_are_the_papers_cameras():
    for name, focal in (("cam-25mm", 25.0), ("cam-50mm", 50.0)):
        preset = load_camera_preset(name)
        assert (preset.width, preset.height, preset.pixel_pitch_mm) == (2048, 1536, 0.00345)
        assert (preset.focal_length_mm, preset.f_number, preset.bit_depth) == (focal, 2.8, 12)
        assert preset.intrinsics.camera_matrix[0, 0] == pytest.approx(focal / 0.00345, rel=1e-6)
        assert preset.intrinsics.dist_coeffs.shape == (5,)
    assert load_camera_preset("cam-25mm").ifov_arcsec == pytest.approx(28.46, abs=0.01)
    assert set(shipped_names("cameras")) >= {"cam-25mm", "cam-50mm"}


def test_lab_profile_parses_but_its_devices_are_absent(qapp):
    parsed = parse_profile("lab-example")
    assert parsed.summary()["drivers"] == {
        "display": "qt",
        "stage.screen": "manual",
        "stage.relay": "apt",
        "stage.collimator": "apt",
        "stage.camera": "apt",
        "stage.screen_x": "manual",
        "stage.screen_y": "manual",
        "probe": "serial",
        "camera": "opencv",
    }
    with pytest.raises(DeviceNotFoundError, match="screen 1"):
        load_bench("lab-example")


@pytest.mark.parametrize(
    "edit, message",
    [
        (("[camera]\n", "[camera]\nexposre_us = 5.0\n"), r"\[camera\] unknown key\(s\) exposre_us"),
        (("format_version = 1", "format_version = 7"), "format_version is 7"),
        (("width = 1920", "width = -1920"), r"\[display\] width: must be > 0"),
        (("width = 1920", 'width = "wide"'), r"\[display\] width: must be int"),
        (('[probe]\ndriver = "sim"', '[probe]\ndriver = "thermo"'), "must be one of sim, serial"),
        (("[stages.relay]\n", "[stages.relay]\nlimits_mm = [1.0]\n"), "list of 2 numbers"),
        (("exposure_us = 10000.0", "exposure_us = 1e9"), "exposure_us 1e\\+09 is outside"),
        (('camera_preset = "cam-25mm"', 'camera_preset = "cam-99mm"'), "no camera preset named"),
        (('clock = "realtime"', 'clock = "sundial"'), "must be one of manual, realtime"),
        (('name = "sim"', 'name = "sim"\n[extra]\n'), r"unknown key\(s\) extra"),
    ],
)
def test_malformed_profiles_name_file_key_and_fix(tmp_path, edit, message):
    old, new = edit
    assert old in SIM
    path = write(tmp_path, SIM.replace(old, new, 1))
    with pytest.raises(ProfileError, match=message) as caught:
        load_bench(path)
    assert str(tmp_path) in str(caught.value) or "camera preset named" in message


def test_missing_devices_are_named(tmp_path):
    no_probe = SIM.replace('[probe]\ndriver = "sim"\ncelsius = 22.0\n', "")
    with pytest.raises(ProfileError, match=r"\[probe\] is missing; add the table"):
        load_bench(write(tmp_path, no_probe))
    no_relay_stage = SIM.replace('[stages.relay]\ndriver = "sim"\n', "")
    with pytest.raises(ProfileError, match="no relay stage"):
        load_bench(write(tmp_path, no_relay_stage))


def test_unreadable_profiles(tmp_path):
    with pytest.raises(ProfileError, match="cannot be read as TOML"):
        load_bench(write(tmp_path, "format_version = = 1"))
    with pytest.raises(ProfileError, match="no such file"):
        load_bench(str(tmp_path / "absent.toml"))
    with pytest.raises(ProfileError, match="shipped: .*sim-50mm"):
        load_bench("simm")


def test_simulated_stages_move_in_simulated_time(tmp_path):
    bench = load_bench(write(tmp_path, SIM.replace('clock = "realtime"', 'clock = "manual"')))
    clock, relay = sim_clock(bench), bench.stages["relay"]
    start, t0 = relay.position_mm, clock.now()
    relay.move_by(4.0)  # at 2 mm/s
    assert relay.is_moving and relay.position_mm == start
    clock.advance(1.0)
    assert relay.position_mm == pytest.approx(start + 2.0)
    relay.wait()
    assert clock.now() - t0 == pytest.approx(2.0)
    assert relay.position_mm == pytest.approx(start + 4.0) and not relay.is_moving
    frame_time = clock.now()
    bench.camera.grab()  # an exposure takes simulated time too
    assert clock.now() > frame_time


def test_truth_refuses_real_benches_and_bad_points(qapp):
    bench = load_bench("sim", seed=0)
    with pytest.raises(HardwareError, match=r"\(N, 2\)"):
        truth.screen_to_camera(bench, [1.0, 2.0])
    fake = Bench("real", bench.display, object(), {}, bench.probe, bench.optics)
    with pytest.raises(HardwareError, match="not simulated"):
        truth.screen_to_camera(fake, [[1.0, 2.0]])
    with pytest.raises(SettingError):
        bench.camera.set_gain(99.0)


def test_simulated_facility_with_a_manual_screen_stage(tmp_path):
    text = SIM.replace('[stages.screen]\ndriver = "sim"', '[stages.screen]\ndriver = "manual"')
    asked = []

    def operator(name, target_mm):
        asked.append(name)
        return target_mm + 0.004  # the operator lands 4 um off and reads it back

    bench = load_bench(write(tmp_path, text), seed=1, operator=operator)
    screen = bench.stages["screen"]
    assert screen.kind == "manual"
    assert screen.position_mm == bench.settings["paraxial_targets_mm"]["screen"]
    before = truth.screen_to_camera(bench, [[959.5, 599.5]])
    screen.move_by(2.0)
    assert asked == ["screen"]
    after = truth.screen_to_camera(bench, [[959.5, 599.5]])
    assert not np.allclose(before, after)  # the twin follows the confirmed position


def test_a_ten_bit_simulated_display_takes_uint16_frames(tmp_path):
    bench = load_bench(write(tmp_path, SIM.replace("bit_depth = 8", "bit_depth = 10")), seed=0)
    frame = np.zeros((1200, 1920), np.uint16)
    frame[600, 960] = 1023
    bench.show(frame)
    assert bench.display.radiometry.dn_for(1.0) == 1023
    eight = load_bench(write(tmp_path, SIM, "eight.toml"), seed=0)
    lit = np.zeros((1200, 1920), np.uint8)
    lit[600, 960] = 255
    eight.show(lit)
    # full radiance, as DN 255 on 8 bits gives (the same seed: the same spot and noise)
    ten_max, eight_max = (float(b.camera.grab().data.max()) for b in (bench, eight))
    assert ten_max == pytest.approx(eight_max, rel=0.03)
    eight.close()
    frame[600, 960] = 1024
    with pytest.raises(FrameFormatError, match="10-bit range"):
        bench.display.show(frame)
    with pytest.raises(FrameFormatError, match="uint16"):
        bench.display.show(frame.astype(np.uint8))
