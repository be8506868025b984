"""Mutation fuzz of the feasibility map .npz: every mutant is refused naming the file or sane."""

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

from retina_gui.core.preliminary.feasibility import (
    DesignClass,
    feasibility_map,
    load_feasibility_map,
)

EXAMPLES = 300
NAME = "map.npz"
MAP = feasibility_map(np.linspace(100, 400, 5), np.linspace(150, 500, 4), [4.0, 10.0, 16.0])


ARRAYS = saved_arrays(MAP.save)
MUTANTS = st.one_of(byte_mutants(npz_bytes(ARRAYS)), array_mutants(ARRAYS, npz_bytes))
read = load_feasibility_map


def use(found) -> None:
    """Axes positive and increasing, classes known and on the grid, FoVs in (0, 180)."""
    for axis in (found.relay_focal_mm, found.collimator_focal_mm):
        assert axis.ndim == 1 and axis.size and np.all(axis > 0) and np.all(np.diff(axis) > 0)
    assert found.classes.shape == (found.relay_focal_mm.size, found.collimator_focal_mm.size)
    assert set(np.unique(found.classes)) <= {int(c) for c in DesignClass}
    assert found.fov_deg.ndim == 1 and np.all((found.fov_deg > 0) & (found.fov_deg < 180))
    assert sum(found.counts().values()) == found.classes.size
    found.class_at(float(found.relay_focal_mm[0]), float(found.collimator_focal_mm[-1]))


def test_a_valid_map_reads_back_identically(tmp_path):
    MAP.save(tmp_path / NAME)
    found = read(tmp_path / NAME)
    assert np.array_equal(found.classes, MAP.classes) and found.limits == MAP.limits
    assert np.array_equal(found.relay_focal_mm, MAP.relay_focal_mm)
    use(found)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_feasibility_map(data):
    assert_held(NAME, data, read, use)
