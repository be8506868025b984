"""One live-view frame on the twin: grab, display-ready image (block maxima at the view's scale,
levels, saturation mask) and the centroid overlay's spots, beside the bare grab of the same frame
(the baseline every displayed frame pays). `ratio_to_baseline` is timed in the same test (see
conftest.py); other_ratios["display_only"] is the whole frame's time over the frame's without the
overlay (grab and display-ready image only).
"""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.imaging.centroids import detect_spots
from retina_gui.core.imaging.display_patterns import dot_grid_px, render_pattern
from retina_gui.ui.live.display import prepare

VIEW_FACTOR = 2  # a 2048 x 1536 frame in a view about 1000 px wide


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=1)
    display = bench.display
    bench.show(render_pattern("dots", display.width, display.height, display.bit_depth))
    bench.camera.set_exposure(1500.0)
    yield bench
    bench.close()


@pytest.fixture(scope="module")
def camera(bench):
    return bench.camera


@pytest.mark.benchmark(group="live view frame")
def test_live_view_frame(benchmark, ratio_to_baseline, bench, camera):
    shown = prepare(camera.grab(), VIEW_FACTOR)

    def display_only():
        return prepare(camera.grab(), VIEW_FACTOR, shown)

    def live_frame():
        live = display_only()
        return live, detect_spots(live.frame.data).xy_px

    live, xy = benchmark(live_frame)
    assert live.image.shape == (768, 1024) and live.image.dtype == np.uint16
    assert live.image.max() == live.frame.data.max() and len(xy) >= 9
    display = bench.display
    dots = truth.screen_to_camera(bench, dot_grid_px(display.width, display.height))
    assert np.all(np.linalg.norm(xy[:, None] - dots[None], axis=2).min(axis=1) < 1.0)
    ratio_to_baseline(live_frame, camera.grab, "bare grab", others={"display_only": display_only})
