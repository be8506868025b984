"""Mutation fuzz of camera preset TOML files: every mutant is refused naming the file, or is a
camera with a pinhole calibration, ordered ranges and a sane noise model."""

import math

import numpy as np
import tomllib
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st
from toml_writer import toml_bytes

from hardware.config import RESOURCES
from hardware.presets import CameraPreset, load_camera_preset

EXAMPLES = 300
NAME = "camera.toml"
VALID_BYTES = (RESOURCES / "cameras" / "cam-25mm.toml").read_bytes()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(tomllib.loads(VALID_BYTES.decode()), toml_bytes)
)


def read(path):
    return load_camera_preset(str(path))


def use(preset: CameraPreset) -> None:
    matrix = preset.intrinsics.camera_matrix
    assert np.all(np.isfinite(matrix)) and matrix[0, 0] > 0 and matrix[1, 1] > 0
    assert 0 <= matrix[0, 2] <= preset.width and 0 <= matrix[1, 2] <= preset.height, matrix
    assert 0 < preset.width <= 100_000 and 0 < preset.height <= 100_000
    low, high = preset.exposure_range_us
    assert 0 < low <= high, preset.exposure_range_us
    assert preset.gain_range_db[0] <= preset.gain_range_db[1]
    assert preset.noise.dark_level_dn < 2**preset.bit_depth, preset.noise
    assert all(r > 0 for r in preset.spot_rms_radius_um) and preset.spot_field_mm[0] >= 0
    assert math.isfinite(preset.fov_deg) and 0 < preset.fov_deg < 180, preset.fov_deg


def test_the_shipped_preset_reads(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    preset = read(path)
    assert preset.width == 2048 and preset.intrinsics.camera_matrix[0, 0] == 7246.3768
    use(preset)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_camera_preset(data):
    assert_held(NAME, data, read, use)
