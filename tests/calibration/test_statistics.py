import numpy as np
import pytest

from retina_gui.core.calibration.error_model import HomographyErrorModel
from retina_gui.core.calibration.pipeline import screen_ifov_arcsec
from retina_gui.core.calibration.projection import (
    ScreenCamera,
    camera_ifov_arcsec,
    screen_camera,
)
from retina_gui.core.calibration.statistics import (
    angular_error_arcsec,
    distribution,
    pixel_error,
    summary,
)
from retina_gui.core.errors import RetinaError

from .synthetic import camera_25mm


def test_angular_error_of_known_angles():
    a = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]])
    b = np.array([[np.tan(np.radians(1 / 3600)), 0.0], [0.1, 0.0], [0.0, np.tan(np.radians(0.5))]])
    assert np.allclose(angular_error_arcsec(a, b), [1.0, 0.0, 1800.0], rtol=1e-9, atol=1e-9)


def test_pixel_error_goes_through_the_ideal_camera():
    camera = camera_25mm()
    f = camera.camera_matrix[0, 0]
    error = pixel_error([[0.0, 0.0]], [[1 / f, -2 / f]], camera)
    assert np.allclose(error, [[1.0, -2.0]])


def test_summary_and_distribution():
    values = np.arange(1, 101, dtype=float)
    stats = summary(values)
    assert stats["mean"] == 50.5 and stats["max"] == 100 and stats["p50"] == 50.5
    assert np.isclose(stats["p99"], 99.01)
    hist = distribution(np.random.default_rng(0).normal(10, 2, 5000), bins=40)
    assert np.isclose(np.sum(hist.pdf * np.diff(hist.edges)), 1.0)
    assert np.isclose(hist.cdf[-1], 1.0) and np.all(np.diff(hist.cdf) >= 0)
    with pytest.raises(RetinaError, match="no point was matched"):
        summary([])


def test_ifovs():
    camera = camera_25mm()
    assert np.isclose(camera_ifov_arcsec(camera), 3.45e-3 / 25 * 206264.806, rtol=1e-6)
    screen = ScreenCamera(1920, 1200, -5000.0)
    identity = HomographyErrorModel(np.eye(3))
    assert np.isclose(screen_ifov_arcsec(screen, identity), 206264.806 / 5000, rtol=1e-4)
    twice = HomographyErrorModel(np.diag([2.0, 2.0, 1.0]))
    assert np.isclose(screen_ifov_arcsec(screen, twice), 2 * 206264.806 / 5000, rtol=1e-4)


def test_single_lens_screen_camera_is_upright_at_the_collimator_focal_length():
    screen = screen_camera(1920, 1200, 9.6e-3, 54.0, None, inverted=False)
    assert np.isclose(screen.focal_px, 54.0 / 9.6e-3)
    with pytest.raises(RetinaError, match="pitch"):
        screen_camera(1920, 1200, 0.0, 54.0, None, inverted=False)


def test_the_error_figures_are_written_with_and_without_the_error_field(tmp_path):
    from retina_gui.core.calibration.report import write_error_figures

    rng = np.random.default_rng(0)
    error_px = rng.normal(0, 0.05, (200, 2))
    error_arcsec = np.linalg.norm(error_px, axis=1) * 28.0
    plain = write_error_figures(tmp_path, "a", error_arcsec, error_px, 28.0, 36.0)
    assert [p.name for p in plain] == ["a_pdf_cdf.png", "a_2d_pdf.png"]
    field = write_error_figures(
        tmp_path, "b", error_arcsec, error_px, 28.0, 36.0, rng.uniform(0, 2000, (200, 2))
    )
    assert len(field) == 3 and all(p.stat().st_size > 1000 for p in field)
