"""One scene on the bench, headless: what the compensation preview shows, measured."""

import numpy as np
import pytest

from hardware.profile import load_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.preview import MoonSettings, PreviewRequest, StarSettings, preview_scene

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bench_and_calibration():
    bench = load_bench("sim", seed=4)
    yield bench, calibrate_bench(bench, "sim").calibration
    bench.close()


def test_a_star_field_is_compensated_shown_and_measured(bench_and_calibration):
    bench, calibration = bench_and_calibration
    request = PreviewRequest("star field", "subpixel", stars=StarSettings(n_stars=120, seed=2))
    shown = preview_scene(bench, calibration, request)
    stats = shown.errors.statistics
    assert shown.mode == "subpixel" and stats["matched"] >= 0.97 * stats["stars"]
    # paper section 5.3: 99 % below 8 arcsec (one frame of 120 stars: its p99 is its second
    # worst star, 2.9-6.1 arcsec over 18 star seeds on this bench)
    assert stats["error_arcsec"]["p99"] < 8.0
    pixelic = preview_scene(bench, calibration, PreviewRequest("star field", "pixelic"))
    screen_ifov = calibration.statistics["screen_ifov_arcsec"]
    assert stats["error_arcsec"]["p50"] < pixelic.errors.statistics["error_arcsec"]["p50"]
    assert pixelic.errors.statistics["error_arcsec"]["p99"] < screen_ifov


def test_a_moon_lands_on_its_truth_ellipse(bench_and_calibration):
    bench, calibration = bench_and_calibration
    request = PreviewRequest("Moon", moon=MoonSettings(phase_angle_deg=60.0))
    shown = preview_scene(bench, calibration, request)
    assert shown.mode == "pixelic" and shown.display.shape == (1200, 1920)
    assert abs(shown.errors.statistics["mean_offset_px"]) < 0.2
    assert np.percentile(np.abs(shown.errors.offset_px), 95) < 1.0


def test_an_image_scene_needs_its_file(bench_and_calibration, tmp_path):
    bench, calibration = bench_and_calibration
    with pytest.raises(RetinaError, match="needs an image"):
        preview_scene(bench, calibration, PreviewRequest("image file"))
    with pytest.raises(RetinaError, match="not a readable image"):
        preview_scene(bench, calibration, PreviewRequest("image file", image_path=tmp_path / "x"))
