"""Mutation fuzz of the camera envelope .npz: every mutant is refused naming the file or sane."""

import numpy as np
from fuzzing import (
    array_mutants,
    assert_held,
    byte_mutants,
    fuzz_settings,
    npz_bytes,
    saved_arrays,
)
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.preliminary.envelope import (
    camera_envelope,
    camera_fov_deg,
    load_camera_envelope,
)
from retina_gui.core.preliminary.feasibility import DesignClass

EXAMPLES = 300
NAME = "envelope.npz"
ENVELOPE = camera_envelope(200, 300, np.linspace(10, 100, 6), [6.0, 8.0, 11.0])
ARRAYS = saved_arrays(ENVELOPE.save)
MUTANTS = st.one_of(byte_mutants(npz_bytes(ARRAYS)), array_mutants(ARRAYS, npz_bytes))
read = load_camera_envelope


def use(found) -> None:
    """Parameters positive, axes increasing, the grids of one shape and matching the axes."""
    assert min(found.relay_focal_mm, found.collimator_focal_mm, found.f_number) > 0
    focal, diagonal = found.camera_focal_mm, found.sensor_diagonal_mm
    for axis in (focal, diagonal):
        assert axis.ndim == 1 and axis.size and np.all(axis > 0) and np.all(np.diff(axis) > 0)
    grid = (focal.size, diagonal.size)
    assert np.allclose(found.fov_deg, camera_fov_deg(focal[:, None], diagonal[None, :]))
    assert np.allclose(found.pupil_mm, focal / found.f_number)
    assert found.classes.shape == grid
    assert set(np.unique(found.classes)) <= {int(c) for c in DesignClass}
    for name in ("lens_usage_pct", "camera_distance_mm"):
        values = getattr(found, name)
        assert values.shape == grid and np.all(np.isfinite(values)) and np.all(values >= 0), name


def test_a_valid_envelope_reads_back_identically(tmp_path):
    ENVELOPE.save(tmp_path / NAME)
    found = read(tmp_path / NAME)
    assert np.array_equal(found.classes, ENVELOPE.classes) and found.limits == ENVELOPE.limits
    assert np.array_equal(found.lens_usage_pct, ENVELOPE.lens_usage_pct)
    use(found)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_camera_envelope(data):
    assert_held(NAME, data, read, use)
