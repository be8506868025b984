"""A sky campaign frame end to end on the twin (scene from the catalogue at its attitude,
compensation, show, grab, save, evaluate by the reference tracker), beside the grab alone of the
same display frame: the baseline every campaign frame pays.

`frames_per_s` in the extra info is the end-to-end rate; run with `taskset -c 0` for one core.
"""

import itertools

import pytest

from hardware.profile import load_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.hil.campaign import load_campaign_spec
from retina_gui.core.hil.campaign.run import _run_frame, _scene
from retina_gui.core.hil.campaign.sky import SkyCampaign, sky_radiometry


@pytest.fixture(scope="module")
def sky(tmp_path_factory):
    bench = load_bench("sim", seed=1)
    calibration = calibrate_bench(bench, "sim").calibration
    spec = load_campaign_spec("resources/campaigns/sky.toml")
    bench.camera.set_exposure(spec.exposure_us)
    curve = bench.display.radiometry
    campaign = SkyCampaign(calibration, spec, sky_radiometry(bench, spec, 14.0), curve)
    yield bench, calibration, spec, campaign, tmp_path_factory.mktemp("sky")
    bench.close()


@pytest.mark.benchmark(group="sky-frame")
def test_sky_frame_end_to_end(benchmark, sky):
    bench, calibration, spec, campaign, out = sky
    frames = itertools.count()

    def one_frame() -> dict:
        index = next(frames)
        scene = _scene(calibration, spec, index, bench.display.radiometry, None, campaign, None)
        entry, _ = _run_frame(bench, calibration, spec, out, scene, index, campaign)
        return entry

    entry = benchmark(one_frame)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean
    assert entry["solution"]["solved"] and entry["files"]


@pytest.mark.benchmark(group="sky-frame")
def test_grab_alone_baseline(benchmark, sky):
    bench, calibration, spec, campaign, _ = sky
    frame = campaign.frame(0, spec.exposure_us)
    bench.show(frame.scene.display_dn)
    grabbed = benchmark(bench.camera.grab)
    assert grabbed.data.max() > 0
