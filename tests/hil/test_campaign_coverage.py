"""Sensor coverage in campaigns: on the `sim` twin with its screen centred (the default margin,
the centred budget) a star campaign loses no star to coverage; a twin sized to the paper's exact
fill reports the stars its display could not show instead of dropping them."""

from contextlib import closing

import pytest
from exact_fill import exact_fill_profile

from hardware.profile import load_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.centring import centre_screen
from retina_gui.core.hil.campaign import campaign_spec_from_dict, run_campaign
from retina_gui.core.hil.campaign.scene import frame_stars

pytestmark = pytest.mark.slow


def star_spec(frames: int) -> dict:
    stars = {"n_stars": 150, "magnitudes": [2.0, 5.0], "min_separation_px": 20.0}
    return {"format_version": 1, "kind": "stars", "frames": frames, "seed": 5, "stars": stars}


@pytest.fixture(scope="module")
def exact_fill(tmp_path_factory):
    """The seed-2 twin sized to the paper's exact fill (its screen misses ~1.7 mm of the sensor)
    and its calibration."""
    path = exact_fill_profile(tmp_path_factory.mktemp("exact"))
    with closing(load_bench(str(path), seed=2)) as bench:
        return str(path), calibrate_bench(bench, "exact").calibration


def test_a_star_campaign_on_the_centred_twin_loses_no_star_to_coverage(tmp_path):
    spec = campaign_spec_from_dict(star_spec(3))
    with closing(load_bench("sim", seed=2)) as bench:  # 1.2 mm short of the sensor's edge
        centre_screen(bench, screen_camera_for_bench(bench))
        calibration = calibrate_bench(bench, "sim").calibration
        result = run_campaign(bench, calibration, spec, tmp_path / "run")
    assert result.frames == 3 and result.failed_frames == []
    assert result.stars_off_screen == 0 and result.to_dict()["stars_off_screen"] == 0
    stats = [frame["statistics"] for frame in result.per_frame]
    assert all(s["stars_off_screen"] == 0 and s["stars"] > 100 for s in stats)
    assert sum(s["matched"] for s in stats) >= 0.95 * sum(s["stars"] for s in stats)


def test_a_twin_with_the_exact_fill_reports_the_stars_it_could_not_show(exact_fill, tmp_path):
    path, calibration = exact_fill
    spec = campaign_spec_from_dict(star_spec(2))
    lost = [frame_stars(calibration, spec, index).off_screen for index in range(2)]
    assert sum(lost) > 0  # the screen does not reach the sensor's edge rows
    with closing(load_bench(path, seed=2)) as bench:
        result = run_campaign(bench, calibration, spec, tmp_path / "run")
    per_frame = [frame["statistics"]["stars_off_screen"] for frame in result.per_frame]
    assert per_frame == lost and result.stars_off_screen == sum(lost)
