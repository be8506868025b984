"""Mutation fuzz of the points CSV (`retina sim truth --points`): every mutant is refused naming
the file, or read to finite screen points."""

import numpy as np
from fuzzing import assert_held, fuzz_settings, text_mutants
from hypothesis import given

from retina_gui.cli.bench import read_points

EXAMPLES = 300
NAME = "points.csv"
VALID = b"x,y\n100.5,200.25\n960,600\n1800.75,1100\n"


def use(points) -> None:
    assert points.ndim == 2 and points.shape[1] == 2 and len(points) >= 1
    assert np.all(np.isfinite(points))


def test_a_valid_file_reads_back(tmp_path):
    (tmp_path / NAME).write_bytes(VALID)
    points = read_points(tmp_path / NAME)
    assert points.tolist() == [[100.5, 200.25], [960.0, 600.0], [1800.75, 1100.0]]


@fuzz_settings(EXAMPLES)
@given(text_mutants(VALID))
def test_fuzz_points_csv(data):
    assert_held(NAME, data, read_points, use)
