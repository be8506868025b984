"""The shared camera description: presets are CameraOptics; FoV, pupil and IFoV from the optics."""

import dataclasses

import numpy as np
import pytest

from hardware.base import CameraOptics, SettingError
from hardware.presets import load_camera_preset
from hardware.profile import load_bench

ARCSEC_PER_RAD = 180.0 * 3600.0 / np.pi


@pytest.mark.parametrize(("name", "focal_mm"), [("cam-25mm", 25.0), ("cam-50mm", 50.0)])
def test_presets_are_camera_optics_with_the_papers_f_2_8_objectives(name, focal_mm):
    preset = load_camera_preset(name)
    assert isinstance(preset, CameraOptics)
    assert (preset.focal_length_mm, preset.f_number) == (focal_mm, 2.8)  # section 4.3: f/2.8
    assert preset.pupil_mm == pytest.approx(focal_mm / 2.8)
    assert preset.sensor_height_mm == pytest.approx(1536 * 0.00345)
    assert preset.sensor_width_mm == pytest.approx(2048 * 0.00345)
    # a pixel at the principal point subtends atan(pitch / f), within 1e-8 of pitch / f
    assert preset.ifov_arcsec == pytest.approx(np.arctan(0.00345 / focal_mm) * ARCSEC_PER_RAD)
    half_height = np.arctan(1536 * 0.00345 / 2 / focal_mm)
    assert preset.fov_deg == pytest.approx(np.degrees(2 * half_height))


def test_the_25mm_camera_ifov_is_28_5_arcsec_and_fov_12_1_deg():
    preset = load_camera_preset("cam-25mm")
    assert preset.ifov_arcsec == pytest.approx(28.46, abs=0.01)
    assert preset.fov_deg == pytest.approx(12.10, abs=0.01)


def test_preset_optics_alone_compare_equal_to_the_shared_type():
    preset = load_camera_preset("cam-50mm")
    fields = {f.name: getattr(preset, f.name) for f in dataclasses.fields(CameraOptics)}
    optics = CameraOptics(**fields)
    assert (optics.pupil_mm, optics.ifov_arcsec, optics.fov_deg) == (
        preset.pupil_mm,
        preset.ifov_arcsec,
        preset.fov_deg,
    )


def test_the_simulated_bench_is_designed_for_the_camera_fov():
    bench = load_bench("sim", seed=0)
    preset = load_camera_preset(bench.optics.camera_preset)
    assert bench.optics.design_fov_deg == preset.fov_deg
    bench.close()


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("focal_length_mm", 0.0, "focal_length_mm must be a positive number"),
        ("f_number", float("nan"), "f_number must be a positive number"),
        ("pixel_pitch_mm", -0.003, "pixel_pitch_mm must be a positive number"),
        ("height", 1536.5, "height is a pixel count"),
    ],
)
def test_bad_optics_name_the_field(key, value, match):
    good = {
        "focal_length_mm": 25.0,
        "f_number": 2.8,
        "width": 2048,
        "height": 1536,
        "pixel_pitch_mm": 0.00345,
    }
    with pytest.raises(SettingError, match=match):
        CameraOptics(**{**good, key: value})
