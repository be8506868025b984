import numpy as np
import pytest

from retina_gui.core.calibration.error_model import (
    Polynomial2D,
    error_model_from_dict,
    fit_error_model,
    fit_homography_model,
    fit_polynomial,
    select_degree,
)
from retina_gui.core.calibration.statistics import angular_error_arcsec
from retina_gui.core.errors import RetinaError

from .synthetic import SyntheticFacility, grid_los


def test_polynomial_reproduces_an_exact_cubic():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.1, 0.1, (400, 2))
    truth = np.column_stack(
        [xy[:, 0] + 3 * xy[:, 0] ** 3 - xy[:, 1] ** 2, xy[:, 1] + xy[:, 0] * xy[:, 1]]
    )
    poly, _ = fit_polynomial(xy, truth, degree=3)
    probe = rng.uniform(-0.1, 0.1, (100, 2))
    expected = np.column_stack(
        [
            probe[:, 0] + 3 * probe[:, 0] ** 3 - probe[:, 1] ** 2,
            probe[:, 1] + probe[:, 0] * probe[:, 1],
        ]
    )
    assert np.max(np.abs(poly(probe) - expected)) < 1e-12


def test_degree_two_cannot_fit_a_cubic():
    xy = grid_los(20)
    truth = xy + 3 * xy**3
    poly, _ = fit_polynomial(xy, truth, degree=2)
    assert np.max(np.abs(poly(xy) - truth)) > 1e-5


def test_high_degree_stays_well_conditioned():
    xy = grid_los(40, 0.1)
    facility = SyntheticFacility()
    poly, _ = fit_polynomial(xy, facility.forward(xy), degree=9)
    assert np.max(angular_error_arcsec(poly(xy), facility.forward(xy))) < 1e-3


def test_error_model_forward_and_inverse_fit_the_synthetic_facility():
    facility = SyntheticFacility(rotation_deg=1.0, scale=1.05)
    los_s = grid_los(30)
    los_f = facility.forward(los_s)
    model, _ = fit_error_model(los_s, los_f, degree=5)
    assert np.max(angular_error_arcsec(model.forward(los_s), los_f)) < 0.05
    assert np.max(angular_error_arcsec(model.inverse(los_f), los_s)) < 0.05
    round_trip = model.inverse(model.forward(los_s))
    assert np.max(angular_error_arcsec(round_trip, los_s)) < 0.1


def test_robust_fit_ignores_outliers_that_spoil_plain_least_squares():
    rng = np.random.default_rng(3)
    facility = SyntheticFacility()
    los_s = grid_los(30)
    los_f = facility.forward(los_s) + rng.normal(0, 2e-6, los_s.shape)
    bad = rng.choice(len(los_s), 30, replace=False)
    los_f[bad] += rng.normal(0, 3e-4, (30, 2))
    good = np.setdiff1d(np.arange(len(los_s)), bad)
    plain, _ = fit_polynomial(los_f, los_s, 4)
    for robust in ("huber", "tukey"):
        fitted, weights = fit_polynomial(los_f, los_s, 4, robust=robust)
        plain_error = np.median(angular_error_arcsec(plain(los_f[good]), los_s[good]))
        robust_error = np.median(angular_error_arcsec(fitted(los_f[good]), los_s[good]))
        assert robust_error < 0.5 * plain_error
        assert weights[bad].mean() < 0.5 * weights[good].mean()


def test_select_degree_prefers_the_true_degree_over_overfitting():
    rng = np.random.default_rng(5)
    los_f = rng.uniform(-0.1, 0.1, (600, 2))
    los_s = los_f + 0.5 * los_f**3 + rng.normal(0, 1e-6, los_f.shape)  # D^-1 is a cubic
    best, rms = select_degree(los_s, los_f, range(1, 9))
    assert best == 3
    assert rms[1] > 10 * rms[best]


def test_homography_model_fits_a_pure_projective_warp_but_not_distortion():
    los_s = grid_los(20)
    matrix = np.array([[1.01, 0.02, 1e-3], [-0.02, 0.99, -2e-3], [0.05, -0.03, 1.0]])
    homogeneous = np.column_stack([los_s, np.ones(len(los_s))]) @ matrix.T
    los_f = homogeneous[:, :2] / homogeneous[:, 2:]
    model = fit_homography_model(los_s, los_f)
    assert np.max(angular_error_arcsec(model.forward(los_s), los_f)) < 1e-3
    assert np.max(angular_error_arcsec(model.inverse(los_f), los_s)) < 1e-3
    distorted = SyntheticFacility(k1=0.5).forward(los_s)
    assert (
        np.max(
            angular_error_arcsec(fit_homography_model(los_s, distorted).forward(los_s), distorted)
        )
        > 10
    )


def test_models_round_trip_through_dict():
    los_s = grid_los(20)
    los_f = SyntheticFacility().forward(los_s)
    model, _ = fit_error_model(los_s, los_f, degree=4)
    again = error_model_from_dict(model.to_dict())
    assert np.array_equal(again.inverse(los_f), model.inverse(los_f))
    homography = fit_homography_model(los_s, los_f)
    assert np.allclose(
        error_model_from_dict(homography.to_dict()).forward(los_s), homography.forward(los_s)
    )


@pytest.mark.parametrize(
    "bad",
    [
        {"kind": "spline"},
        {"kind": "polynomial", "forward": {}},
        {"kind": "homography", "matrix": [[1, 0], [0, 1]]},
    ],
)
def test_malformed_models_are_refused(bad):
    with pytest.raises(RetinaError):
        error_model_from_dict(bad)


def test_polynomial_refuses_wrong_coefficient_count():
    data = {
        "basis": "legendre",
        "degree": 3,
        "centre": [0, 0],
        "scale": [1, 1],
        "coefficients": [[0, 0]] * 5,
    }
    with pytest.raises(RetinaError, match="expected 10 x 2"):
        Polynomial2D.from_dict(data)


def test_fit_refuses_too_few_points_with_the_fix():
    with pytest.raises(RetinaError, match="lower the degree"):
        fit_polynomial(grid_los(3), grid_los(3), degree=5)


def test_grid_evaluation_equals_pointwise_evaluation():
    los_s = grid_los(25)
    model, _ = fit_error_model(los_s, SyntheticFacility().forward(los_s), degree=6)
    x, y = np.linspace(-0.12, 0.12, 31), np.linspace(-0.09, 0.08, 17)
    gx, gy = np.meshgrid(x, y)
    pointwise = model.forward(np.column_stack([gx.ravel(), gy.ravel()])).reshape(17, 31, 2)
    assert np.allclose(model.forward_on_grid(x, y), pointwise, rtol=0, atol=1e-14)
    homography = fit_homography_model(los_s, SyntheticFacility().forward(los_s))
    expected = homography.forward(np.column_stack([gx.ravel(), gy.ravel()])).reshape(17, 31, 2)
    assert np.allclose(homography.forward_on_grid(x, y), expected)
