"""Live camera view: the latest frame on a throttled timer, levels, exposure, overlays, saving.

The camera streams on its own thread into a one-frame mailbox; a display thread makes the newest
frame ready for the view (block maxima at the view's pixel size, levels, saturation mask: see
`display`) in reused buffers, and a QTimer shows the newest ready one at most `REFRESH_MS` apart
(never one signal per camera frame); frames the view cannot keep up with are dropped, never
queued. Spot detection for the centroid overlay runs on a thread of its own (`overlay`) on the
newest full-resolution frame shown whenever the previous detection is done.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from pyqtgraph.widgets import ColorMapMenu as colormap_menu
from PySide6.QtCore import QPointF, QRectF, QSignalBlocker, QTimer
from PySide6.QtGui import QTransform
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QWidget,
)

from hardware.base import Frame
from retina_gui.core.imaging.auto_exposure import auto_expose
from retina_gui.core.imaging.display_patterns import PATTERNS, render_pattern
from retina_gui.core.storage.frames import save_frame_tiff
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.live.display import (
    DisplayPipeline,
    FrameMailbox,
    LiveImage,
    eight_bit,
    prepare,
)
from retina_gui.ui.live.overlay import SpotOverlay
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

REFRESH_MS = 20  # at most 50 displayed frames per second, whatever the camera's rate
HISTOGRAM_INTERVAL_S = 0.25  # the levels histogram is redrawn at most this often
# centroid overlay: a detection starts at most this often, so it leaves the stream its CPU
OVERLAY_INTERVAL_S = 0.1
SATURATION_RGBA = (255, 0, 0, 200)
SATURATION_LUT = np.array([(0, 0, 0, 0), SATURATION_RGBA], dtype=np.ubyte)


def histogram_of(image: pg.ImageItem) -> pg.HistogramLUTItem:
    """pyqtgraph's levels histogram of `image`, built without importing matplotlib.pyplot: its
    gradient's colour-map menu does so to list matplotlib's uncategorised maps (49 MB resident
    here, and a pyplot backend chosen in the GUI); the menu goes without that one submenu."""
    leftovers = getattr(colormap_menu, "find_mpl_leftovers", None)
    if leftovers is None:  # a pyqtgraph without the lookup
        return pg.HistogramLUTItem(image)
    colormap_menu.find_mpl_leftovers = list  # no leftovers: the "Others" submenu is not added
    try:
        return pg.HistogramLUTItem(image)
    finally:
        colormap_menu.find_mpl_leftovers = leftovers


class LiveViewPanel(Panel):
    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.mailbox = FrameMailbox()
        self.pipeline = DisplayPipeline(self.mailbox)
        self.pipeline.start()
        self.overlay = SpotOverlay(OVERLAY_INTERVAL_S, self)
        self.overlay.detected.connect(self._show_spots)
        self.overlay.failed.connect(
            lambda error: self.banner.show_message(f"centroids: {user_message(error)}")
        )
        self.frame: Frame | None = None
        self.live: LiveImage | None = None  # the frame on show, ready for display
        self.painted: tuple[LiveImage, tuple] | None = None  # the frame painted, at its levels
        self.frames_shown = 0
        self.spots = None  # the overlay's spots, as drawn
        self.spots_due: tuple | None = None  # (spots, frame) to draw with the next frame shown
        self.spots_text = ""  # what the status line says of the spots drawn
        self.stream_started = False  # the camera's stream is up (not only asked for)

        self.view = pg.GraphicsLayoutWidget()
        self.view_box = self.view.addViewBox(lockAspect=True, invertY=True)
        # column-major like pyqtgraph's default: images go in as .T. `image` holds the frame's
        # DN image and its levels, for the histogram, and is not drawn: `shown` is, the 8-bit
        # image the display thread made at those levels (no 16-bit scaling on the GUI thread)
        self.image = pg.ImageItem()
        self.shown = pg.ImageItem()
        self.view_box.addItem(self.shown)
        self.image_factor = 1  # the shown image's block size in camera pixels
        self.histogram = histogram_of(self.image)
        # redrawn on a clock, not with each frame, and its levels with it: its np.histogram and
        # repaint (moving the level region rescales its axis) cost more than showing the frame
        # does; the image's own levels follow each frame (see _show)
        self.image.sigImageChanged.disconnect(self.histogram.imageChanged)
        self.histogram_drawn_at = -np.inf
        self.histogram_top = 0  # the DN axis's range: 0 to this less one (see draw_histogram)
        self.view.addItem(self.histogram)
        self.saturated = pg.ImageItem()
        self.saturated.setZValue(10)
        self.view_box.addItem(self.saturated)
        self.centroids = pg.ScatterPlotItem(
            size=12, symbol="o", pen=pg.mkPen((0, 220, 0), width=1.5), brush=None
        )
        self.centroids.setZValue(11)
        self.view_box.addItem(self.centroids)
        cross_pen = pg.mkPen((0, 180, 255), width=1)
        self.cross_h = pg.InfiniteLine(angle=0, pen=cross_pen, movable=False)
        self.cross_v = pg.InfiniteLine(angle=90, pen=cross_pen, movable=False)
        for line in (self.cross_h, self.cross_v):
            line.setZValue(12)
            self.view_box.addItem(line)

        self.live_button = QPushButton("Start live")
        self.live_button.setCheckable(True)
        self.grab_button = QPushButton("Grab one")
        self.exposure = QDoubleSpinBox()
        self.exposure.setDecimals(0)
        self.exposure.setSuffix(" µs")
        self.exposure.setKeyboardTracking(False)
        self.gain = QDoubleSpinBox()
        self.gain.setDecimals(1)
        self.gain.setSuffix(" dB")
        self.gain.setKeyboardTracking(False)
        self.auto_button = QPushButton("Auto exposure")
        self.show_centroids = QCheckBox("centroids")
        self.show_centroids.setChecked(True)
        self.show_saturation = QCheckBox("saturated")
        self.show_saturation.setChecked(True)
        self.auto_levels = QCheckBox("auto levels")
        self.auto_levels.setChecked(True)
        self.auto_levels.setToolTip(
            "levels follow each frame (its background to its brightest pixel); untick to lock "
            "them and set them on the histogram"
        )
        self.pattern = QComboBox()
        self.pattern.addItems(PATTERNS)
        self.pattern.setPlaceholderText("shown by another panel")
        # display.frame_counter just after this panel's last pattern (None while one is on its
        # way): a later count means another panel has shown something since
        self.shown_counter: int | None = -1
        self.save_button = QPushButton("Save frame…")
        self.readout = QLabel("x —, y —: —")
        self.rate = QLabel("— fps")
        self.info = QLabel("")

        controls = QHBoxLayout()
        for widget in (
            self.live_button,
            self.grab_button,
            QLabel("exposure"),
            self.exposure,
            QLabel("gain"),
            self.gain,
            self.auto_button,
            QLabel("display"),
            self.pattern,
            self.auto_levels,
            self.show_centroids,
            self.show_saturation,
            self.save_button,
        ):
            controls.addWidget(widget)
        controls.addStretch(1)
        status = QHBoxLayout()
        status.addWidget(self.readout, 1)
        status.addWidget(self.info, 1)
        status.addWidget(self.rate)
        self.content.addLayout(controls)
        self.content.addWidget(self.view, 1)
        self.content.addLayout(status)

        self.timer = QTimer(self)
        self.timer.setInterval(REFRESH_MS)
        self.timer.timeout.connect(self.refresh)

        self.live_button.toggled.connect(self.set_live)
        self.grab_button.clicked.connect(self.grab_one)
        self.exposure.valueChanged.connect(self._set_exposure)
        self.gain.valueChanged.connect(self._set_gain)
        self.auto_button.clicked.connect(self.run_auto_exposure)
        self.pattern.textActivated.connect(self.show_pattern)
        self.save_button.clicked.connect(self.choose_save_path)
        self.show_centroids.toggled.connect(lambda on: self.centroids.setVisible(on))
        self.show_saturation.toggled.connect(self._show_saturation)
        self.auto_levels.toggled.connect(self._lock_levels)
        self.histogram.sigLevelsChanged.connect(self._on_levels_changed)
        self.shown.scene().sigMouseMoved.connect(self._on_mouse_moved)
        workbench.bench_changed.connect(lambda _bench: self.attach_bench())
        self.attach_bench()

    # -- bench -----------------------------------------------------------------------------------

    def attach_bench(self) -> None:
        self.set_live(False)
        bench = self.workbench.bench
        enabled = bench is not None
        for widget in (
            self.live_button,
            self.grab_button,
            self.auto_button,
            self.exposure,
            self.gain,
            self.pattern,
        ):
            widget.setEnabled(enabled)
        if bench is None:
            self.info.setText("no bench connected")
            return
        camera = bench.camera
        for box, (low, high), value in (
            (self.exposure, camera.exposure_range_us, camera.exposure_us),
            (self.gain, camera.gain_range_db, camera.gain_db),
        ):
            box.blockSignals(True)
            box.setRange(low, high)
            box.setValue(value)
            box.blockSignals(False)
        # the camera's frame in view from the start: the first frame comes at the view's scale
        self.view_box.setRange(QRectF(0, 0, camera.width, camera.height), padding=0)
        k = camera.intrinsics.camera_matrix
        self.cross_v.setPos(float(k[0, 2]))
        self.cross_h.setPos(float(k[1, 2]))
        self.info.setText(f"{camera.name}: {camera.width}×{camera.height}, {camera.bit_depth} bit")

    def set_live(self, on: bool) -> None:
        """Start or stop the camera stream and the display timer."""
        bench = self.workbench.bench
        if self.live_button.isChecked() != on:
            self.live_button.blockSignals(True)
            self.live_button.setChecked(on)
            self.live_button.blockSignals(False)
        self.live_button.setText("Stop live" if on else "Start live")
        if bench is None:
            self.timer.stop()
            return
        camera = bench.camera
        if on and not self.timer.isActive():  # a real camera may take a while to start acquiring
            mailbox = self.mailbox
            self.stream_started = False
            self.tasks.submit(
                "start live",
                lambda _progress: camera.start_stream(mailbox.put),
                lambda _none: setattr(self, "stream_started", True),
            )
            self.timer.start()
            self.workbench.record("live", streaming=True)
        elif not on and self.timer.isActive():
            self.timer.stop()
            self.draw_histogram()  # of the last frame shown
            self._draw_spots()

            def stop(_progress) -> None:  # waits for the frame in flight: not on this thread
                if camera.is_streaming:
                    camera.stop_stream()

            # queued after any pending start: the panel's tasks run one at a time, in order
            self.tasks.submit("stop live", stop)
            self.workbench.record("live", streaming=False)

    def grab_one(self) -> None:
        bench = self.workbench.bench
        if bench is None:
            return
        lock = self.workbench.device_lock

        def grab(progress):
            with lock:
                return bench.camera.grab()

        self.tasks.submit("grab", grab, self.show_frame)

    def _set_exposure(self, value: float) -> None:
        self._set_camera("exposure", lambda camera: camera.set_exposure(value))

    def _set_gain(self, value: float) -> None:
        self._set_camera("gain", lambda camera: camera.set_gain(value))

    def _set_camera(self, what: str, apply) -> None:
        bench = self.workbench.bench
        if bench is not None:
            self.tasks.submit(f"set {what}", lambda _progress: apply(bench.camera), key=what)

    def run_auto_exposure(self) -> None:
        bench = self.workbench.bench
        if bench is None:
            return
        lock = self.workbench.device_lock
        was_live = self.live_button.isChecked()
        self.set_live(False)  # the stream would grab alongside the iteration

        def run(progress):
            with lock:
                return auto_expose(bench.camera, progress=progress, criterion="auto")

        def done(result) -> None:
            self._on_auto_exposure(result)
            self.set_live(was_live)

        self.tasks.submit("auto exposure", run, done)

    def _on_auto_exposure(self, result) -> None:
        self.exposure.blockSignals(True)
        self.exposure.setValue(result.exposure_us)
        self.exposure.blockSignals(False)
        self.show_frame(result.frame)
        self.workbench.record(
            "auto_exposure",
            exposure_us=result.exposure_us,
            level=result.level,
            converged=result.converged,
        )
        if not result.converged:
            self.banner.show_message(f"Auto exposure did not settle: {result.reason}.")

    def choose_pattern(self, name: str) -> None:
        """Pick a pattern as the user does in the box: shown on the display, named in the box."""
        self.pattern.setCurrentText(name)
        self.show_pattern(name)

    def show_pattern(self, name: str) -> None:
        bench = self.workbench.bench
        if bench is None:
            return
        display = bench.display
        frame = render_pattern(name, display.width, display.height, display.bit_depth)
        self.shown_counter = None

        def show(_progress) -> int:
            display.show(frame)
            return display.frame_counter

        self.tasks.submit(
            "display pattern", show, lambda n: setattr(self, "shown_counter", n), key="pattern"
        )
        self.workbench.record("display_pattern", pattern=name)

    def follow_camera(self, exposure_us: float, gain_db: float) -> None:
        """The exposure and gain boxes show the camera's, whoever set them last (another
        panel, a campaign, auto exposure), unless the user is typing in one."""
        for box, value in ((self.exposure, exposure_us), (self.gain, gain_db)):
            if not box.hasFocus() and box.value() != value:
                with QSignalBlocker(box):
                    box.setValue(value)

    def follow_display(self) -> None:
        """No pattern name when another panel has put something else on the display."""
        bench = self.workbench.bench
        if bench is None:
            return
        if self.shown_counter is None:  # our pattern is on its way to the display
            return
        others = bench.display.frame_counter != self.shown_counter
        if others and self.pattern.currentIndex() != -1:
            with QSignalBlocker(self.pattern):
                self.pattern.setCurrentIndex(-1)

    def showEvent(self, event) -> None:  # noqa: N802 - Qt's name
        bench = self.workbench.bench
        if bench is not None:
            self.follow_camera(bench.camera.exposure_us, bench.camera.gain_db)
        self.follow_display()
        super().showEvent(event)

    # -- showing frames --------------------------------------------------------------------------

    def refresh(self) -> None:
        """Timer tick: show the newest prepared frame if one arrived since the last tick."""
        live = self.pipeline.take()
        if live is not None:
            self._show(live)
        self.pipeline.factor = self.display_factor()
        self.follow_display()
        bench = self.workbench.bench
        if self.stream_started and bench is not None and not bench.camera.is_streaming:
            self._on_stream_lost(bench.camera.stream_error)

    def display_factor(self) -> int:
        """Camera pixels per side of a displayed pixel: about the view's own pixel size."""
        width, height = self.view_box.viewPixelSize()
        return max(1, int(min(width, height)))

    def _on_stream_lost(self, error: BaseException | None) -> None:
        """The camera's stream ended by itself (unplugged, powered off): stop and say what to do."""
        self.stream_started = False
        self.set_live(False)
        cause = user_message(error) if error is not None else "the camera stopped streaming"
        self.banner.show_message(
            f"Live view stopped: {cause}. Check the camera's cable and power, then press "
            "Start live again (or Bench ▸ Connect to reopen the bench)."
        )
        self.workbench.record("live", streaming=False, lost=cause)

    def show_frame(self, frame: Frame) -> None:
        """Show one frame (a grab, auto exposure's last): made ready here, on the GUI thread."""
        self._show(prepare(frame, self.display_factor()))

    def _show(self, live: LiveImage) -> None:
        first = self.frame is None
        self.live, frame = live, live.frame
        self.frame = frame
        self.frames_shown += 1
        self.follow_camera(frame.exposure_us, frame.gain_db)
        follow = self.auto_levels.isChecked() or first
        levels = {"levels": live.levels} if follow else {}  # else the histogram's, as locked
        self.image.setImage(live.image.T, autoLevels=False, **levels)  # not drawn: no render
        self._paint_shown()
        self._show_saturation()
        self._draw_spots()  # in this frame's repaint, not one of their own
        now = time.monotonic()
        if not self.timer.isActive() or now - self.histogram_drawn_at >= HISTOGRAM_INTERVAL_S:
            self.draw_histogram()
        if first or live.factor != self.image_factor:
            scale = QTransform.fromScale(live.factor, live.factor)
            self.shown.setTransform(scale)
            self.saturated.setTransform(scale)
            self.image_factor = live.factor
        if first:
            self.view_box.autoRange()
        if self.show_centroids.isChecked():
            self.overlay.offer(frame)

    def draw_histogram(self) -> None:
        """The shown frame's histogram, with its levels while they follow each frame, on a DN
        axis from 0 to the power of two above the frame's brightest pixel: the axis (10 ms to
        draw) is redrawn when that changes, not with every frame's range."""
        live = self.live
        if live is not None:
            if self.auto_levels.isChecked():
                self.histogram.setLevels(*live.levels)
            brightest = max(int(live.image.max()), 15)
            top = min(1 << brightest.bit_length(), 1 << live.frame.bit_depth)
            if top != self.histogram_top:
                self.histogram.setHistogramRange(0, top - 1, padding=0.02)
                self.histogram_top = top
        self.histogram.imageChanged()
        self.histogram_drawn_at = time.monotonic()
        self.write_status()

    def _lock_levels(self, follow: bool) -> None:
        """Locked at the levels on show: the image's, which the histogram's may lag (it is
        drawn 4 times a second while streaming)."""
        if follow:
            self.pipeline.levels = None
        elif self.image.image is not None:
            self.histogram.setLevels(*(float(level) for level in self.image.getLevels()))
            self._on_levels_changed()

    def _on_levels_changed(self, *_histogram) -> None:
        """Levels set on the histogram: the frame on show painted at them now and, locked, the
        next frames made at them by the display thread."""
        if self.live is None:
            return
        if not self.auto_levels.isChecked():
            self.pipeline.levels = tuple(float(level) for level in self.image.getLevels())
        self._paint_shown()

    def _paint_shown(self) -> None:
        """Paint the frame on show at the image's levels (unless it is painted so already): the
        display thread's 8-bit image where it was made at them, as every frame is but the one
        on show when the levels change."""
        live = self.live
        levels = tuple(float(level) for level in self.image.getLevels())
        if self.painted is not None and self.painted[0] is live and self.painted[1] == levels:
            return
        shown = live.shown if levels == live.shown_levels else eight_bit(live.image, levels)
        self.shown.setImage(shown.T, autoLevels=False)  # 8 bits at no levels: painted as is
        self.painted = live, levels

    def _show_saturation(self) -> None:
        """The shown frame's saturated pixels in red, when asked for and it has any."""
        live = self.live
        on = live is not None and live.clipped and self.show_saturation.isChecked()
        if on:
            self.saturated.setImage(live.saturated.T, lut=SATURATION_LUT, levels=(0, 1))
        self.saturated.setVisible(on)

    def _show_spots(self, spots, frame: Frame) -> None:
        """The overlay: the spots of `frame` (a frame or a few behind the one on show while
        streaming: detection runs at most every OVERLAY_INTERVAL_S), named in the status line;
        while streaming drawn with the next frame shown (one repaint for both: the view's
        repaint, its image with it, cost as much as the frame's own)."""
        self.spots_due = spots, frame
        if not self.timer.isActive():
            self._draw_spots()

    def _draw_spots(self) -> None:
        """Draw the spots due, if any."""
        if self.spots_due is None:
            return
        (spots, frame), self.spots_due = self.spots_due, None
        self.spots = spots
        xy = spots.xy_px
        self.centroids.setData(xy[:, 0], xy[:, 1])
        self.spots_text = (
            f"spots of frame {frame.frame_id}: {len(spots)}, exposure "
            f"{frame.exposure_us:.0f} µs, gain {frame.gain_db:.1f} dB"
        )
        if not self.timer.isActive():
            self.write_status()

    def write_status(self) -> None:
        """The status line: the camera's frame rate and the overlay's spots. While streaming it is
        written as often as the histogram is drawn, not with each frame or detection: each text
        written has the panel's controls repainted with it (about 4 ms)."""
        rate = self.mailbox.rate_hz()
        self.rate.setText(f"{rate:.1f} fps" if rate else "— fps")
        if self.spots_text:
            self.info.setText(self.spots_text)

    def _on_mouse_moved(self, scene_pos: QPointF) -> None:
        point = self.view_box.mapSceneToView(scene_pos)
        self.show_readout(point.x(), point.y())

    def show_readout(self, x: float, y: float) -> None:
        """Cursor readout: pixel (x, y) in OpenCV's convention and its value."""
        if self.frame is None:
            return
        col, row = int(np.floor(x)), int(np.floor(y))
        height, width = self.frame.data.shape
        if 0 <= row < height and 0 <= col < width:
            self.readout.setText(f"x {col}, y {row}: {int(self.frame.data[row, col])}")
        else:
            self.readout.setText(f"x {col}, y {row}: outside the frame")

    # -- saving ----------------------------------------------------------------------------------

    def choose_save_path(self) -> None:
        if self.frame is None:
            self.banner.show_message("No frame yet: start live or grab one first.")
            return
        path, _ = QFileDialog.getSaveFileName(
            self, "Save frame", "frame.tiff", "TIFF (*.tiff *.tif)"
        )
        if path:
            self.save_frame(Path(path))

    def save_frame(self, path: Path) -> None:
        frame = self.frame
        bench = self.workbench.bench
        extra = {"camera": bench.camera.name, "bench": self.workbench.profile} if bench else {}
        extra["display_pattern"] = self.pattern.currentText()
        self.tasks.submit(
            "save frame",
            lambda _progress: save_frame_tiff(path, frame, **extra),
            lambda saved: self.workbench.record("frame_saved", path=str(saved)),
        )

    # -- session, screenshot, shutdown -----------------------------------------------------------

    def session_state(self) -> dict[str, Any]:
        return {
            "pattern": self.pattern.currentText(),
            "centroids": self.show_centroids.isChecked(),
            "saturation": self.show_saturation.isChecked(),
        }

    def restore_session(self, state: dict[str, Any]) -> None:
        if state.get("pattern") in PATTERNS:
            self.pattern.setCurrentText(state["pattern"])
        self.show_centroids.setChecked(bool(state.get("centroids", True)))
        self.show_saturation.setChecked(bool(state.get("saturation", True)))

    def populate(self) -> None:
        self.choose_pattern("dots")
        self.grab_one()

    def shutdown(self) -> None:
        self.set_live(False)
        super().shutdown()
        self.pipeline.stop()
        self.overlay.stop()


register_panel("live", "Live camera", LiveViewPanel)
