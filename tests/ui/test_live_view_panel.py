"""Live camera view on the simulated bench: streaming, overlays, readout, exposure, saving."""

import numpy as np
import pytest

from retina_gui.core.imaging.display_patterns import dot_grid_px, render_pattern
from retina_gui.core.storage.frames import load_frame_tiff
from retina_gui.ui.live.panel import LiveViewPanel
from retina_gui.ui.workbench import Workbench


@pytest.fixture
def panel(qtbot, sim_bench):
    panel = LiveViewPanel(Workbench(sim_bench))
    qtbot.addWidget(panel)
    yield panel
    panel.shutdown()


def show_dots(panel, qtbot):
    panel.choose_pattern("dots")
    display = panel.workbench.bench.display
    expected = render_pattern("dots", display.width, display.height, display.bit_depth)
    qtbot.waitUntil(lambda: np.array_equal(display.current_frame(), expected), timeout=5000)


def test_live_stream_shows_frames_on_a_throttled_timer(panel, qtbot):
    show_dots(panel, qtbot)
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.workbench.bench.camera.is_streaming, timeout=5000)
    qtbot.waitUntil(lambda: panel.frames_shown >= 3, timeout=10000)
    qtbot.waitUntil(lambda: panel.rate.text() != "— fps", timeout=5000)
    assert float(panel.rate.text().split()[0]) > 0
    panel.live_button.click()
    assert not panel.timer.isActive()
    qtbot.waitUntil(lambda: not panel.workbench.bench.camera.is_streaming, timeout=5000)


def test_grabbed_dots_are_found_and_the_cursor_reads_the_pixel(panel, qtbot):
    show_dots(panel, qtbot)
    panel.exposure.setValue(3000)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.spots is not None, timeout=10000)
    display = panel.workbench.bench.display
    assert len(panel.spots) == len(dot_grid_px(display.width, display.height)) == 63
    x, y = panel.spots.xy_px[0]
    panel.show_readout(x, y)
    value = int(panel.frame.data[int(np.floor(y)), int(np.floor(x))])
    assert panel.readout.text() == f"x {int(np.floor(x))}, y {int(np.floor(y))}: {value}"
    k = panel.workbench.bench.camera.intrinsics.camera_matrix
    assert panel.cross_v.value() == pytest.approx(k[0, 2])
    assert panel.cross_h.value() == pytest.approx(k[1, 2])


def test_saturated_pixels_are_highlighted(panel, qtbot):
    show_dots(panel, qtbot)
    panel.exposure.setValue(200000)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame is not None and panel.frame.exposure_us == 200000)
    saturated = int(np.count_nonzero(panel.frame.data >= 0.98 * 4095))  # the full well clips
    assert saturated > 0
    assert int(np.count_nonzero(panel.saturated.image)) == saturated


def test_auto_exposure_brings_the_bright_pixels_to_the_target(panel, qtbot):
    panel.choose_pattern("grid")
    panel.exposure.setValue(50)
    panel.auto_button.click()
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=20000)
    assert panel.exposure.value() > 50
    assert np.percentile(panel.frame.data, 99.9) / 4095 == pytest.approx(0.7, rel=0.06)


def test_auto_exposure_of_a_dot_pattern_leaves_no_spot_saturated(panel, qtbot):
    show_dots(panel, qtbot)
    panel.exposure.setValue(50)
    panel.auto_button.click()
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=20000)
    qtbot.waitUntil(lambda: panel.spots is not None, timeout=10000)
    peaks = panel.spots.peak_dn - panel.spots.background_dn
    assert panel.spots.peak_dn.max() < 0.98 * 4095  # none clipped (4054 of 4095 before)
    assert np.percentile(peaks, 95) / 4095 == pytest.approx(0.7, rel=0.06)


def test_levels_follow_each_frame_until_locked(panel, qtbot):
    panel.grab_one()  # a dark display: a dark frame first
    qtbot.waitUntil(lambda: panel.frame is not None, timeout=10000)
    show_dots(panel, qtbot)
    panel.exposure.setValue(3000)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame.exposure_us == 3000, timeout=10000)
    low, high = panel.view.getLevels()
    assert high == panel.frame.data.max() > 10 * low  # a spot's peak is white, not clipped
    assert low == pytest.approx(np.percentile(panel.frame.data[::4, ::4], 1.0))
    panel.auto_levels.setChecked(False)  # locked: the next frame keeps them
    panel.exposure.setValue(1500)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame.exposure_us == 1500, timeout=10000)
    assert panel.view.getLevels() == (low, high)


def test_the_controls_show_what_others_did_to_the_devices(panel, qtbot):
    show_dots(panel, qtbot)
    bench = panel.workbench.bench
    bench.camera.set_exposure(2974.0)  # e.g. a campaign's exposure
    bench.display.show(render_pattern("grid", bench.display.width, bench.display.height))
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame is not None, timeout=10000)
    assert panel.exposure.value() == 2974.0
    panel.refresh()
    assert panel.pattern.currentIndex() == -1 and panel.pattern.currentText() == ""
    assert panel.pattern.placeholderText() == "shown by another panel"
    bench.camera.set_exposure(1200.0)
    panel.hide()
    panel.show()  # coming back to the tab reads the camera
    assert panel.exposure.value() == 1200.0


def test_save_frame_writes_a_16_bit_tiff_with_metadata(panel, qtbot, tmp_path):
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame is not None, timeout=10000)
    path = tmp_path / "frame.tiff"
    panel.save_frame(path)
    qtbot.waitUntil(lambda: path.exists() and not panel.tasks.is_busy(), timeout=10000)
    pixels, metadata = load_frame_tiff(path)
    np.testing.assert_array_equal(pixels, panel.frame.data)
    assert metadata["camera"] == panel.workbench.bench.camera.name
    assert metadata["exposure_us"] == panel.frame.exposure_us


def test_without_a_bench_the_controls_are_disabled(qtbot):
    panel = LiveViewPanel(Workbench())
    qtbot.addWidget(panel)
    assert not panel.live_button.isEnabled() and panel.info.text() == "no bench connected"
    panel.shutdown()
