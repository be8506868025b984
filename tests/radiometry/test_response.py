"""The measured display curve: a monotone spline on its knots with RadiometricCurve's interface."""

import numpy as np
import pytest

from hardware.base import DisplayCurve, RadiometricCurve
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import intensity_to_dn
from retina_gui.core.radiometry.response import DisplayResponse, response_from_dict

KNOTS = np.array([1, 2, 4, 8, 16, 32, 64, 128, 255], dtype=float)


def gamma_response(gamma: float, knots=KNOTS) -> DisplayResponse:
    return DisplayResponse(8, knots, (knots / 255) ** gamma, np.full(len(knots), 1e-4))


def test_a_power_law_is_reproduced_exactly_between_sparse_knots():
    response, nominal = gamma_response(2.2), RadiometricCurve(2.2, 8)
    dn = np.linspace(0, 255, 2041)
    assert np.allclose(response.radiance(dn), nominal.radiance(dn), rtol=1e-9, atol=1e-15)
    assert response.radiance(0.0) == 0.0 and response.radiance(255) == 1.0
    assert response.deviation_from(nominal) < 1e-9
    assert response.deviation_from(RadiometricCurve(2.25, 8)) > 0.05


def test_dn_for_rounds_to_the_nearest_dn_as_the_nominal_curve_does():
    response, nominal = gamma_response(2.2), RadiometricCurve(2.2, 8)
    intensity = np.linspace(0, 1, 5001)
    assert np.array_equal(response.dn_for(intensity), nominal.dn_for(intensity))
    assert response.dn_for(2.0) == 255 and response.dn_for(-1.0) == 0
    assert response.dn_for(0.5).dtype == np.uint8
    assert isinstance(response, DisplayCurve) and response.dn_max == 255


def test_a_measured_curve_serves_where_the_nominal_one_does():
    response = gamma_response(2.25)
    frame = intensity_to_dn(np.array([[0.0, 0.25], [1.0, 0.5]]), response)
    expected = np.rint(np.array([[0.0, 0.25], [1.0, 0.5]]) ** (1 / 2.25) * 255)
    assert np.array_equal(frame, expected)


def test_a_bent_curve_stays_monotone_and_through_its_knots():
    knots = np.array([1, 3, 10, 40, 100, 200, 255.0])
    radiance = np.array([1e-5, 2e-5, 1e-3, 0.1, 0.11, 0.6, 1.0])  # a plateau and a knee
    response = DisplayResponse(8, knots, radiance, np.zeros(7))
    fine = response.radiance(np.linspace(0, 255, 10001))
    assert np.all(np.diff(fine) >= 0)
    assert np.allclose(response.radiance(knots), radiance, rtol=1e-12)


@pytest.mark.parametrize(
    ("knots", "radiance", "match"),
    [
        ([1, 255], [0.0, 1.0], "from above 0"),
        ([1, 100, 255], [0.1, 0.05, 1.0], "monotone"),
        ([1, 100, 250], [0.1, 0.5, 1.0], "ending at 255"),
        ([0, 255], [0.1, 1.0], "whole DN in 1..255"),
        ([1, 255], [0.1, 0.9], "exactly 1"),
        ([255], [1.0], ">= 2"),
    ],
)
def test_impossible_knots_are_refused(knots, radiance, match):
    with pytest.raises(RetinaError, match=match):
        DisplayResponse(8, np.array(knots, float), np.array(radiance), np.zeros(len(knots)))


def test_dict_round_trip_and_a_bad_key_named(tmp_path):
    response = gamma_response(2.17)
    again = response_from_dict(response.to_dict(), tmp_path / "r.json")
    assert np.array_equal(again.knots_radiance, response.knots_radiance)
    assert again.bit_depth == 8
    bad = {**response.to_dict(), "knots_sigma": [-1.0] * len(KNOTS)}
    with pytest.raises(RetinaError, match=r"r\.json.*knots_sigma"):
        response_from_dict(bad, tmp_path / "r.json")


def test_the_twins_true_curve_is_its_hidden_gamma():
    bench = load_bench("sim", seed=2)
    try:
        gamma = truth.hidden_errors(bench)["display_gamma"]
        dn = np.array([0.0, 10.0, 128.0, 255.0])
        assert np.allclose(truth.display_response(bench, dn), (dn / 255) ** gamma, rtol=1e-12)
        assert truth.display_response(bench, 255.0) == 1.0 and 0.02 <= abs(gamma - 2.2) <= 0.05
    finally:
        bench.close()
