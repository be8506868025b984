"""Live camera view on the simulated bench: streaming, overlays, readout, exposure, saving."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.base import Frame
from hardware.sim import truth
from retina_gui.core.imaging.display_patterns import dot_grid_px, render_pattern
from retina_gui.core.storage.frames import load_frame_tiff
from retina_gui.ui.live.display import (
    DisplayPipeline,
    FrameMailbox,
    block_max,
    block_shape,
    display_levels,
    prepare,
)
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
    panel.workbench.bench.wait(0.1)  # lit at the panel's next refresh: a grab sees it alone


def assert_the_dots_in_view(panel, spots, missing: int = 0) -> None:
    """`spots` are the shown dots where the twin's truth puts them (jitter aside), all of those
    well inside the frame but `missing`, and the overlay draws them."""
    bench = panel.workbench.bench
    display, camera = bench.display, bench.camera
    truth_xy = truth.screen_to_camera(bench, dot_grid_px(display.width, display.height))
    inside = np.all((truth_xy >= 50) & (truth_xy < [camera.width - 50, camera.height - 50]), 1)
    gaps = np.linalg.norm(spots.xy_px[:, None] - truth_xy[None], axis=2)
    assert np.all(gaps.min(axis=1) < 1.0)  # each spot is a dot
    found = gaps[:, inside].min(axis=0) < 1.0
    assert np.sum(~found) <= missing and inside.sum() >= 9  # each dot is found
    shown = np.column_stack(panel.centroids.getData())
    np.testing.assert_array_equal(shown, spots.xy_px)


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
    panel.exposure.setValue(1000)  # the sharpest dots (~1 px sigma) reach full well at ~1330 us
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.spots is not None, timeout=10000)
    assert_the_dots_in_view(panel, panel.spots)
    assert panel.info.text().startswith(f"spots of frame {panel.frame.frame_id}: ")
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
    clipped = panel.frame.data >= 0.98 * 4095  # the full well clips
    assert clipped.any()
    factor = panel.live.factor  # a displayed pixel is red when one of its camera pixels clipped
    shown = block_max(clipped.view(np.uint8), factor, np.empty(panel.live.image.shape, np.uint8))
    np.testing.assert_array_equal(panel.saturated.image.T, shown)
    assert panel.saturated.isVisible()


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
    low, high = panel.histogram.getLevels()
    assert high == panel.frame.data.max() > 10 * low  # a spot's peak is white, not clipped
    assert low == pytest.approx(np.percentile(panel.frame.data[::4, ::4], 1.0))
    bottom, top = panel.histogram.getHistogramRange()  # 0 to the power of two above the peak
    top_dn = 1 << int(high).bit_length()
    assert bottom == pytest.approx(-0.02 * (top_dn - 1)) and top == pytest.approx(
        1.02 * (top_dn - 1)
    )
    panel.auto_levels.setChecked(False)  # locked: the next frame keeps them
    panel.exposure.setValue(1500)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.frame.exposure_us == 1500, timeout=10000)
    assert panel.histogram.getLevels() == (low, high)


def test_levels_lock_at_the_frame_on_show_while_streaming(panel, qtbot):
    show_dots(panel, qtbot)
    camera = panel.workbench.bench.camera
    frames = []
    for exposure in (3000.0, 1000.0):
        camera.set_exposure(exposure)
        frames.append(camera.grab())
    panel.timer.start()  # as while streaming: the histogram and its levels 4 times a second
    panel._show(prepare(frames[0], 2))
    panel._show(prepare(frames[1], 2))  # within 0.25 s: the histogram not drawn again
    shown = (panel.live.levels[0], panel.live.levels[1])
    assert tuple(panel.image.getLevels()) == shown != panel.histogram.getLevels()
    panel.auto_levels.setChecked(False)
    panel.timer.stop()
    assert panel.histogram.getLevels() == shown == tuple(panel.image.getLevels())


def test_the_view_paints_the_display_threads_8_bit_image_as_pyqtgraph_would(panel, qtbot):
    import pyqtgraph as pg

    show_dots(panel, qtbot)
    panel.grab_one()
    qtbot.waitUntil(lambda: panel.live is not None, timeout=10000)
    live = panel.live

    def rendered(image, levels):  # pyqtgraph's own 16-to-8-bit rendering of the DN image
        item = pg.ImageItem()
        item.setImage(image.T, autoLevels=False, levels=levels)
        item.render()
        return np.array(pg.functions.ndarray_from_qimage(item.qimage))  # before the item goes

    painted = panel.shown.image.T
    assert painted.dtype == np.uint8 and panel.shown.levels is None  # painted as it is
    np.testing.assert_array_equal(painted, rendered(live.image, live.levels))
    assert painted.max() == 255 and painted.min() == 0
    panel.auto_levels.setChecked(False)  # locked, then set on the histogram
    assert panel.pipeline.levels == live.levels
    panel.histogram.setLevels(100.0, 900.0)
    assert panel.pipeline.levels == (100.0, 900.0)
    np.testing.assert_array_equal(panel.shown.image.T, rendered(live.image, (100.0, 900.0)))
    panel.pipeline.publish(live.frame)  # the display thread's next frame: at the locked levels
    assert panel.pipeline.take().shown_levels == (100.0, 900.0)
    panel.auto_levels.setChecked(True)
    assert panel.pipeline.levels is None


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


def resident_mb() -> float:
    """This process's resident memory (Linux's /proc)."""
    status = Path("/proc/self/status")
    if not status.exists():
        pytest.skip("resident memory is read from /proc")
    line = next(line for line in status.read_text().splitlines() if line.startswith("VmRSS"))
    return int(line.split()[1]) / 1024


@pytest.mark.parametrize("factor", [1, 2, 3, 5])
def test_block_maxima_keep_each_pixel_at_its_brightest(factor):
    data = np.random.default_rng(factor).integers(0, 4096, (37, 53), dtype=np.uint16)
    rows, cols = block_shape(data.shape, factor)
    padded = np.zeros((rows * factor, cols * factor), np.uint16)  # edge blocks cut short
    padded[:37, :53] = data
    expected = padded.reshape(rows, factor, cols, factor).max(axis=(1, 3))
    out = block_max(data, factor, np.empty((rows, cols), np.uint16))
    np.testing.assert_array_equal(out, expected)


def test_the_overlay_detects_the_newest_frame_offered_at_most_every_interval(qtbot):
    from retina_gui.ui.live.overlay import SpotOverlay

    def dots(frame_id, xs):
        data = np.full((120, 160), 60, np.uint16)
        for x in xs:
            data[59:62, x - 1 : x + 2] = 3000
        return Frame(data, 0.0, 1.0, 0.0, frame_id, 12)

    overlay = SpotOverlay(0.3)
    detected, failed = [], []
    overlay.detected.connect(lambda spots, frame: detected.append((time.monotonic(), spots, frame)))
    overlay.failed.connect(failed.append)
    try:
        overlay.offer(dots(0, [40]))
        qtbot.waitUntil(lambda: len(detected) == 1, timeout=5000)
        for frame_id in (1, 2, 3):  # offered while the interval runs: the newest is detected
            overlay.offer(dots(frame_id, [40, 80, 120][:frame_id]))
        qtbot.waitUntil(lambda: len(detected) == 2, timeout=5000)
        qtbot.wait(400)
        assert len(detected) == 2 and detected[1][2].frame_id == 3
        assert detected[1][0] - detected[0][0] >= 0.3 - 0.02  # not before the interval
        np.testing.assert_allclose(np.sort(detected[1][1].xy_px[:, 0]), [40, 80, 120], atol=1e-9)
        overlay.offer(Frame(np.zeros(5), 0.0, 1.0, 0.0, 4, 12))  # not a 2-D frame: reported
        qtbot.waitUntil(lambda: len(failed) == 1, timeout=5000)
        assert "2-D grey frame" in str(failed[0])
        overlay.offer(dots(5, [40]))  # the thread lives on
        qtbot.waitUntil(lambda: len(detected) == 3, timeout=5000)
    finally:
        overlay.stop()
    assert not overlay._thread.is_alive()


def test_the_pipeline_hands_over_the_newest_frame_in_three_reused_buffers():
    pipeline = DisplayPipeline(FrameMailbox(), factor=2)
    frames = [Frame(np.full((30, 40), 100 + i, np.uint16), 0.0, 1.0, 0.0, i, 12) for i in range(8)]
    pipeline.publish(frames[0])
    shown = pipeline.take()
    for frame in frames[1:5]:  # the GUI thread is busy: four frames arrive, none is queued
        pipeline.publish(frame)
    assert shown.frame.frame_id == 0 and np.all(shown.image == 100)  # the one on show untouched
    newest = pipeline.take()
    assert newest.frame.frame_id == 4 and pipeline.take() is None
    assert newest.image.shape == (15, 20) and np.all(newest.image == 104)
    assert newest.levels == display_levels(frames[4].data, 104, 12)
    buffers = {id(shown.image), id(newest.image)}
    for frame in frames[5:]:
        pipeline.publish(frame)
        buffers.add(id(pipeline.take().image))
    assert len(buffers) == 3 and pipeline.prepared == 8


def test_streaming_shows_the_newest_frames_without_stalls_or_memory_growth(
    shown_panel, qtbot, heartbeat
):
    panel = shown_panel(LiveViewPanel)
    show_dots(panel, qtbot)
    panel.exposure.setValue(800)  # no dot clipped (the sharpest reach full well at ~1330 us)
    buffers = set()
    panel.image.sigImageChanged.connect(lambda: buffers.add(id(panel.live.image)))
    heartbeat.start()
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.spots is not None and panel.frames_shown >= 3, timeout=10000)
    resident, shown, received = resident_mb(), panel.frames_shown, panel.mailbox.received
    buffers.clear()  # the first frame was shown as it came, before the view's size was known
    qtbot.wait(2000)
    streamed = panel.mailbox.received - received
    displayed = panel.frames_shown - shown
    panel.live_button.click()
    heartbeat.assert_no_stall(0.05)  # above the baseline (the GIL shared with one busy worker)
    assert resident_mb() - resident < 100
    assert streamed >= 5 and displayed >= 0.6 * streamed  # the view keeps up with the camera
    assert panel.pipeline.factor == 2 and panel.live.image.shape == (768, 1024)
    assert len(buffers) <= 3  # the display's buffers are reused, frame after frame
    live = panel.live
    np.testing.assert_array_equal(live.image, block_max(live.frame.data, 2, np.empty((768, 1024))))
    assert live.image.max() == live.frame.data.max()  # no spot dimmed by the display
    assert panel.histogram.getLevels() == live.levels
    # the widest dot (the field's left edge, x 246 px) lights over 3x the typical spot's area in
    # about 1 frame of 20 at 800 us, rejected as "merged": the frame detected last may be one
    assert_the_dots_in_view(panel, panel.spots, missing=1)
    assert not panel.saturated.isVisible()
    qtbot.waitUntil(lambda: not panel.workbench.bench.camera.is_streaming, timeout=5000)


def test_the_histogram_does_not_load_pyplot():
    """pyqtgraph's colour-map menu would import matplotlib.pyplot (49 MB resident) to list it."""
    script = (
        "import sys\n"
        "from PySide6.QtWidgets import QApplication\n"
        "app = QApplication([])\n"
        "import pyqtgraph as pg\n"
        "from retina_gui.ui.live.panel import histogram_of\n"
        "histogram = histogram_of(pg.ImageItem())\n"
        "assert histogram.gradient.menu is not None\n"
        "print('matplotlib.pyplot' in sys.modules)\n"
    )
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "False"
