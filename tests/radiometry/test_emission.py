"""The emission map: nearest-pixel look-up, 1 outside its rectangle, arrays checked."""

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.radiometry.emission import EmissionMap, emission_from_arrays

VALUES = np.array([[1.01, 0.98, 1.02], [0.97, 1.03, 1.00]], np.float32)
MAP = EmissionMap(10, 20, VALUES, np.full(VALUES.shape, 0.003, np.float32))


def test_at_reads_the_nearest_pixel_and_one_outside():
    xy = np.array([[10.0, 20.0], [11.4, 20.6], [12.49, 21.2], [9.4, 20.0], [13.0, 20.0]])
    assert np.allclose(MAP.at(xy), [1.01, 1.03, 1.00, 1.0, 1.0], atol=1e-6)
    assert MAP.at(np.zeros((0, 2))).shape == (0,)


def test_arrays_round_trip(tmp_path):
    again = emission_from_arrays(MAP.to_arrays(), tmp_path / "e.npz")
    assert (again.x0, again.y0) == (10, 20) and np.array_equal(again.values, VALUES)
    assert again.values.dtype == np.float32 and np.array_equal(again.sigma, MAP.sigma)


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("emission", -VALUES, "outside 0.1..10"),
        ("emission_sigma", -MAP.sigma, "uncertainties outside"),
        ("emission_sigma", np.zeros((3, 2), np.float32), "shape"),
        ("emission_origin_px", np.array([-1, 0]), ">= 0"),
        ("emission", VALUES.astype(complex), "complex"),
    ],
)
def test_bad_arrays_are_refused_naming_the_file(tmp_path, name, value, match):
    arrays = {**MAP.to_arrays(), name: value}
    with pytest.raises(RetinaError, match=match) as error:
        emission_from_arrays(arrays, tmp_path / "e.npz")
    assert "e.npz" in str(error.value)
