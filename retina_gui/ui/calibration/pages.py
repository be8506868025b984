"""The pages of the calibration wizard (paper section 5.2), one per stage of the pipeline.

Each page shows what the panel's worker computed for its stage; the pages share the wizard's
`CalibrationState` and reach the bench through the panel.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (
    QButtonGroup,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QRadioButton,
    QSpinBox,
    QVBoxLayout,
    QWizardPage,
)

from hardware.base import CameraIntrinsics, HardwareError
from retina_gui.core.calibration.acquisition import acquire, session_exposure
from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.bench_match import bench_metadata
from retina_gui.core.calibration.error_model import DEGREES
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics
from retina_gui.core.calibration.patterns import DotPattern, predicted_camera_px, visible_region
from retina_gui.core.calibration.pipeline import (
    CalibrationRun,
    PatternSettings,
    calibration_dot_patterns,
    fit_calibration,
    match_plan,
    plan_calibration,
)
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.compensation.validation import ValidationRun, validate_bench
from retina_gui.core.errors import RetinaError
from retina_gui.ui.calibration.state import (
    CalibrationState,
    WizardHost,
    default_session_dir,
    read_frame,
)
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.plots import (
    ErrorDistributionPlot,
    FrameView,
    PixelErrorPlot,
    Thumbnail,
    make_thumbnail,
)
from retina_gui.ui.common.workers import Progress, debouncer, one_blas_thread

VALIDATION_MODES = ("pixelic", "subpixel")
THUMBNAIL_MS = 200  # the live thumbnail is refreshed on this timer, never per frame
PREVIEW_SCALE = 3  # screen px per preview pixel
PATTERN_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]


def layout_image(
    patterns: list[DotPattern], width: int, height: int, scale: int = PREVIEW_SCALE
) -> pg.ImageItem:
    """The dot layout as a decimated RGB image, one colour per sub-pattern."""
    rgb = np.zeros((height // scale + 1, width // scale + 1, 3), np.uint8)
    for index, pattern in enumerate(patterns):
        cells = np.rint(pattern.dots_px / scale).astype(np.int64)
        rgb[cells[:, 1], cells[:, 0]] = PATTERN_COLOURS[index % len(PATTERN_COLOURS)]
    item = pg.ImageItem(rgb, axisOrder="row-major")
    item.setRect(0, 0, rgb.shape[1] * scale, rgb.shape[0] * scale)
    return item


class WizardPage(QWizardPage):
    """A page that reaches the shared state, the bench and the panel's worker."""

    def __init__(self, panel: WizardHost, title: str, subtitle: str = ""):
        super().__init__()
        self.panel = panel
        self.setTitle(title)
        if subtitle:
            self.setSubTitle(subtitle)
        self.message = QLabel()
        self.message.setWordWrap(True)
        self.message.setStyleSheet("color: #b00020")

    @property
    def state(self) -> CalibrationState:
        return self.panel.state

    def fail(self, error: Exception | str) -> None:
        self.message.setText(error if isinstance(error, str) else user_message(error))


class StartPage(WizardPage):
    """Where the wizard starts, and comes back to after Finish: calibrate the bench anew, or
    validate the current calibration on never-seen targets."""

    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Calibration",
            "Calibrate the connected bench (section 5.2), or check the current calibration on "
            "targets it has never seen (section 5.3).",
        )
        self.new = QRadioButton("New calibration of the connected bench")
        self.validate = QRadioButton("Validate the current calibration")
        self.new.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.new)
        group.addButton(self.validate)
        self.current = QLabel()
        self.current.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addWidget(self.new)
        layout.addWidget(self.validate)
        layout.addWidget(self.current)
        layout.addWidget(self.message)
        layout.addStretch(1)
        panel.workbench.calibration_changed.connect(lambda *_: self.initializePage())

    def initializePage(self) -> None:  # noqa: N802 - Qt's name
        label = self.panel.workbench.calibration_label
        has_current = self.panel.workbench.calibration is not None
        self.validate.setEnabled(has_current)
        if not has_current:
            self.new.setChecked(True)
        self.current.setText(
            f"current calibration: {label}" if has_current else "no calibration is loaded yet"
        )

    def nextId(self) -> int:  # noqa: N802 - Qt's name
        """The validation page for the current calibration, else the first calibration page."""
        if self.validate.isChecked() and self.panel.workbench.calibration is not None:
            return self.panel.page_id("validation")
        return super().nextId()

    def validatePage(self) -> bool:  # noqa: N802 - Qt's name
        """Starting a new calibration or a validation begins from a fresh state."""
        self.panel.state = CalibrationState()
        if self.validate.isChecked():
            self.panel.state.validating = self.panel.workbench.calibration
        return True


class IntrinsicsPage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Camera intrinsics",
            "The camera must be calibrated already (section 5.1): its pinhole matrix and "
            "distortion turn centroids into lines of sight.",
        )
        self.preset = QRadioButton("camera preset of the bench")
        self.opencv = QRadioButton("OpenCV calibration file (cv2.FileStorage YAML/XML/JSON)")
        self.preset.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.preset)
        group.addButton(self.opencv)
        self.path = QLineEdit()
        self.path.setPlaceholderText("camera.yaml")
        browse = QPushButton("Browse…")
        browse.clicked.connect(self.browse)
        self.summary = QLabel()
        layout = QVBoxLayout(self)
        layout.addWidget(self.preset)
        layout.addWidget(self.opencv)
        row = QHBoxLayout()
        row.addWidget(self.path, 1)
        row.addWidget(browse)
        layout.addLayout(row)
        layout.addWidget(self.summary)
        layout.addWidget(self.message)
        layout.addStretch(1)
        self.preset.toggled.connect(self.refresh)
        self.path.textChanged.connect(self.refresh)

    def initializePage(self) -> None:  # noqa: N802 (Qt's name)
        self.refresh()

    def browse(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Camera calibration", "", "OpenCV files (*.yaml *.yml *.xml *.json)"
        )
        if path:
            self.path.setText(path)
            self.opencv.setChecked(True)

    def chosen_intrinsics(self) -> CameraIntrinsics:
        bench = self.panel.bench()
        if self.preset.isChecked():
            return bench.camera.intrinsics
        intrinsics = load_opencv_intrinsics(self.path.text().strip())
        if (intrinsics.width, intrinsics.height) != (bench.camera.width, bench.camera.height):
            raise RetinaError(
                f"the file describes a {intrinsics.width}x{intrinsics.height} camera but the "
                f"bench camera is {bench.camera.width}x{bench.camera.height}: choose its file"
            )
        return intrinsics

    def refresh(self) -> None:
        self.message.clear()
        try:
            k = self.chosen_intrinsics().camera_matrix
        except (RetinaError, HardwareError) as error:
            self.summary.clear()
            self.fail(error)
        else:
            self.summary.setText(
                f"f = ({k[0, 0]:.1f}, {k[1, 1]:.1f}) px, principal point ({k[0, 2]:.1f}, "
                f"{k[1, 2]:.1f}) px"
            )
        self.completeChanged.emit()

    def isComplete(self) -> bool:  # noqa: N802
        return bool(self.summary.text())

    def validatePage(self) -> bool:  # noqa: N802
        try:
            intrinsics = self.chosen_intrinsics()
        except (RetinaError, HardwareError) as error:
            self.fail(error)
            return False
        if self.preset.isChecked():
            self.state.intrinsics = None
            self.state.intrinsics_source = (
                f"camera preset {self.panel.bench().optics.camera_preset}"
            )
        else:
            self.state.intrinsics = intrinsics
            self.state.intrinsics_source = f"OpenCV file {self.path.text().strip()}"
        return True


class PatternPage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Calibration patterns",
            "A jittered dot grid over the screen region the camera sees, split into sparse "
            "sub-patterns so that spots never blend.",
        )
        defaults = PatternSettings()
        self.step = QDoubleSpinBox(minimum=4, maximum=200, value=defaults.step_px, suffix=" px")
        self.split = QSpinBox(minimum=0, maximum=6, value=defaults.split or 0)
        self.split.setSpecialValueText(
            f"auto ({defaults.min_spacing_camera_px:.0f} camera px apart)"
        )
        self.copies = QSpinBox(minimum=1, maximum=4, value=defaults.copies)
        self.held_out = QDoubleSpinBox(minimum=0.1, maximum=0.5, value=0.2, singleStep=0.05)
        self.step.setToolTip("spacing of the dense grid, screen px")
        self.split.setToolTip(
            "sub-patterns per axis (split x split sparse patterns); auto keeps the dots of one "
            "pattern far enough apart in the camera"
        )
        self.held_out.setToolTip("fraction of the dots held out of each fit to choose the degree")
        form = QFormLayout()
        form.addRow("grid spacing", self.step)
        form.addRow("sub-patterns per axis", self.split)
        form.addRow("shifted copies", self.copies)
        form.addRow("held-out fraction", self.held_out)
        self.counts = QLabel()
        self.preview = pg.PlotWidget(title="dot layout on the screen (px)")
        self.preview.invertY(True)
        self.preview.setAspectLocked(True)
        self.preview_items: list = []
        left = QVBoxLayout()
        left.addLayout(form)
        left.addWidget(self.counts)
        left.addWidget(self.message)
        left.addStretch(1)
        layout = QHBoxLayout(self)
        layout.addLayout(left)
        layout.addWidget(self.preview, 1)
        self.refresh_later = debouncer(self, 150, self.refresh)
        for box in (self.step, self.split, self.copies):
            box.valueChanged.connect(lambda *_: self.refresh_when_shown())

    def settings(self) -> PatternSettings:
        return dataclasses.replace(
            self.state.settings,
            step_px=self.step.value(),
            split=self.split.value() or None,
            copies=self.copies.value(),
        )

    def initializePage(self) -> None:  # noqa: N802
        self.refresh()

    def refresh_when_shown(self) -> None:
        """Redraw after a change of the boxes, when this is the wizard's page."""
        wizard = self.wizard()
        if wizard is not None and wizard.currentPage() is self:
            self.refresh_later.start()

    def refresh(self) -> None:
        if self.panel.workbench.bench is None:
            return  # a restored session sets the boxes with no bench connected
        bench, settings = self.panel.bench(), self.settings()
        intrinsics = self.state.intrinsics or bench.camera.intrinsics
        screen = screen_camera_for_bench(bench)

        def layout(progress: Progress):
            region = visible_region(screen, intrinsics, settings.margin_px)
            progress(0.3, "dot layout")
            return region, calibration_dot_patterns(screen, intrinsics, settings)

        self.panel.tasks.submit(
            "dot layout", layout, self.show_layout, on_error=self.fail, key="layout"
        )

    def show_layout(self, result) -> None:
        region, patterns = result
        self.message.clear()
        self.preview.clear()
        screen = screen_camera_for_bench(self.panel.bench())
        self.preview.plot(
            [0, screen.width, screen.width, 0, 0],
            [0, 0, screen.height, screen.height, 0],
            pen=pg.mkPen("w"),
        )
        self.preview.plot(
            [region.x0, region.x1, region.x1, region.x0, region.x0],
            [region.y0, region.y0, region.y1, region.y1, region.y0],
            pen=pg.mkPen((255, 200, 0), style=Qt.PenStyle.DashLine),
        )
        self.preview.addItem(layout_image(patterns, screen.width, screen.height))
        dots = sum(len(p) for p in patterns)
        self.counts.setText(
            f"{len(patterns)} patterns, {dots} dots (about {dots // len(patterns)} per pattern)"
        )

    def validatePage(self) -> bool:  # noqa: N802
        self.state.settings = self.settings()
        self.state.held_out_fraction = self.held_out.value()
        return True


class AcquisitionPage(WizardPage):
    """Shows each pattern, grabs, centroids and writes the result to the session directory."""

    thumbnail_ready = Signal()

    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Acquisition",
            "Each pattern is shown and grabbed once; frames and centroids go to the session "
            "directory as they arrive, so an interrupted acquisition resumes where it stopped.",
        )
        self.session = QLineEdit(str(default_session_dir()))
        browse = QPushButton("Choose / resume…")
        browse.setToolTip("choose a session directory; an interrupted one is resumed")
        browse.clicked.connect(self.browse)
        self.start_button = QPushButton("Start")
        self.pause_button = QPushButton("Pause")
        self.pause_button.setCheckable(True)
        self.cancel_button = QPushButton("Cancel")
        self.start_button.clicked.connect(self.start)
        self.pause_button.toggled.connect(self.set_paused)
        self.cancel_button.clicked.connect(self.cancel)
        self.bar = QProgressBar()
        self.status = QLabel("not started")
        self.view = FrameView("latest frame")
        row = QHBoxLayout()
        row.addWidget(QLabel("session directory"))
        row.addWidget(self.session, 1)
        row.addWidget(browse)
        buttons = QHBoxLayout()
        for button in (self.start_button, self.pause_button, self.cancel_button):
            buttons.addWidget(button)
        buttons.addWidget(self.bar, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addLayout(buttons)
        layout.addWidget(self.status)
        layout.addWidget(self.message)
        layout.addWidget(self.view, 1)
        self.cancel_event = threading.Event()
        self.resume_event = threading.Event()
        self.resume_event.set()
        self._latest: tuple[str, Thumbnail] | None = None
        self._shown = ""
        self._lock = threading.Lock()
        self.running = False
        self.done = False
        self.timer = QTimer(self)
        self.timer.setInterval(THUMBNAIL_MS)
        self.timer.timeout.connect(self.show_latest)
        self._set_buttons()

    def _set_buttons(self) -> None:
        self.start_button.setEnabled(not self.running and not self.done)
        self.pause_button.setEnabled(self.running)
        self.cancel_button.setEnabled(self.running)

    def browse(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Session directory", self.session.text())
        if path:
            self.session.setText(path)

    def initializePage(self) -> None:  # noqa: N802
        self.done = False
        self.status.setText("press Start")
        self._set_buttons()

    def set_paused(self, paused: bool) -> None:
        if paused:
            self.resume_event.clear()
            self.status.setText(self.status.text() + " — paused")
        else:
            self.resume_event.set()
        self.pause_button.setText("Resume" if paused else "Pause")

    def cancel(self) -> None:
        self.cancel_event.set()
        self.resume_event.set()

    def start(self) -> None:
        bench = self.panel.bench()
        state = self.state
        session = Path(self.session.text().strip()).expanduser()
        state.session_dir = session
        self.cancel_event.clear()
        self.pause_button.setChecked(False)
        self.message.clear()
        self.running = True
        self._set_buttons()
        self.timer.start()
        lock = self.panel.workbench.device_lock
        metadata = self.panel.run_settings()

        def run(progress: Progress):
            with lock:
                plan = plan_calibration(bench, state.intrinsics, state.settings)
                session.mkdir(parents=True, exist_ok=True)
                present = sum((session / f"{job.name}.npz").exists() for job in plan.jobs)
                progress(0.0, "exposure")
                exposure = session_exposure(bench, plan.jobs[0].frame, session)

                def report(done: int, total: int, name: str) -> None:
                    frame = read_frame(session, name)
                    if frame is not None:
                        thumb = make_thumbnail(frame)
                        with self._lock:
                            self._latest = (name, thumb)
                    progress(done / total, f"{done} of {total} patterns ({name})")
                    while not self.resume_event.wait(0.05):
                        progress(done / total, f"paused after {done} of {total}")

                captures = acquire(
                    bench,
                    plan.jobs,
                    session,
                    report,
                    self.cancel_event,
                    save_frames=True,
                    settings={**metadata, "exposure_us": exposure},
                )
            return plan, captures, present

        self.panel.tasks.submit(
            "acquisition", one_blas_thread(run), self.finished, self.failed, key="acquisition"
        )

    def show_latest(self) -> None:
        with self._lock:
            latest = self._latest
        if latest is not None and latest[0] != self._shown:
            self._shown = latest[0]
            self.view.show_thumbnail(latest[1])

    def finished(self, result) -> None:
        plan, captures, present = result
        state = self.state
        state.plan, state.captures = plan, captures
        state.loaded_from_session = present
        state.acquired_this_run = len(captures) - present
        self.running, self.done = False, True
        self.timer.stop()
        self.show_latest()
        self.bar.setValue(100)
        self.status.setText(
            f"{len(captures)} patterns: {state.acquired_this_run} acquired now, {present} "
            f"resumed from {state.session_dir}"
        )
        self._set_buttons()
        self.completeChanged.emit()

    def failed(self, error: Exception) -> None:
        self.running = False
        self.timer.stop()
        self.show_latest()
        self._set_buttons()
        self.fail(error)
        self.status.setText("stopped: press Start to resume from the session directory")

    def isComplete(self) -> bool:  # noqa: N802
        return self.done


class ReviewPage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Detection and association",
            "Spots detected in each frame, matched with the dots that were shown.",
        )
        self.counts = QLabel("associating…")
        self.view = FrameView("last pattern: matched and unmatched")
        layout = QVBoxLayout(self)
        layout.addWidget(self.counts)
        layout.addWidget(self.message)
        layout.addWidget(self.view, 1)
        self.done = False

    def initializePage(self) -> None:  # noqa: N802
        self.done = False
        state = self.state
        plan, captures = state.plan, state.captures

        def review(progress: Progress):
            progress(0.1, "associating")
            matches = match_plan(plan, captures)
            last_pattern, last = plan.patterns[-1], captures[-1]
            predicted = predicted_camera_px(last_pattern.dots_px, plan.screen, plan.camera)
            size = (plan.camera.width, plan.camera.height)
            association = associate(predicted, last.spots.xy_px, size)
            frame = read_frame(state.session_dir, last.name)
            thumb = None if frame is None else make_thumbnail(frame)
            return matches, predicted, last, association, thumb

        self.panel.tasks.submit(
            "association", one_blas_thread(review), self.show_review, self.fail, key="review"
        )

    def show_review(self, result) -> None:
        matches, predicted, last, association, thumb = result
        self.state.matches = matches
        if thumb is not None:
            self.view.show_thumbnail(thumb)
        spots = last.spots.xy_px
        self.view.overlay("matched", spots[association.spot_index], (44, 160, 44))
        unmatched = predicted[association.unmatched_dots]
        self.view.overlay("unmatched dots", unmatched, (214, 39, 40), "x", 30.0)
        spurious = spots[association.unmatched_spots]
        self.view.overlay("unmatched spots", spurious, (255, 127, 14), "+", 30.0)
        self.view.overlay("rejected spots", last.spots.rejected_xy_px, (148, 103, 189), "+", 20.0)
        self.counts.setText(
            f"all patterns: {len(matches.dots_px)} matched dots, {matches.unmatched_dots} "
            f"unmatched dots, {matches.outside_dots} outside the frame, "
            f"{matches.unmatched_spots} unmatched spots. Last pattern ({last.name}): "
            f"{len(association)} matched, {len(association.unmatched_dots)} unmatched dots, "
            f"{len(association.unmatched_spots)} unmatched spots, "
            f"{len(last.spots.rejected_xy_px)} rejected spots"
        )
        self.done = True
        self.completeChanged.emit()

    def isComplete(self) -> bool:  # noqa: N802
        return self.done


class FitPage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Fit of the error model",
            "D and D^-1 as bivariate polynomials fitted by least squares; the residuals are the "
            "angle between each screen LoS and D^-1 of its camera LoS.",
        )
        self.degree = QComboBox()
        self.degree.addItem("auto (held-out error)", None)
        for degree in DEGREES:
            self.degree.addItem(str(degree), degree)
        self.robust = QComboBox()
        for label, value in (("none", None), ("Huber", "huber"), ("Tukey", "tukey")):
            self.robust.addItem(label, value)
        self.fit_button = QPushButton("Fit")
        self.fit_button.clicked.connect(self.fit)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        self.pdf = ErrorDistributionPlot("post-fit residuals")
        self.errors_2d = PixelErrorPlot("post-fit 2-D pixel error")
        row = QHBoxLayout()
        row.addWidget(QLabel("degree"))
        row.addWidget(self.degree)
        row.addWidget(QLabel("robust"))
        row.addWidget(self.robust)
        row.addWidget(self.fit_button)
        row.addStretch(1)
        plots = QHBoxLayout()
        plots.addWidget(self.pdf, 1)
        plots.addWidget(self.errors_2d, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(self.summary)
        layout.addWidget(self.message)
        layout.addLayout(plots, 1)

    def initializePage(self) -> None:  # noqa: N802
        self.fit()

    def fit(self) -> None:
        state, bench = self.state, self.panel.bench()
        degree, robust = self.degree.currentData(), self.robust.currentData()
        settings = self.panel.run_settings()
        lock = self.panel.workbench.device_lock
        self.state.run = None
        self.completeChanged.emit()

        def fit(progress: Progress):
            with lock:
                metadata = bench_metadata(bench, settings["profile"])
            metadata["intrinsics_source"] = state.intrinsics_source
            metadata["session_dir"] = str(state.session_dir)
            progress(0.2, "auto degree" if degree is None else f"degree {degree}")
            return fit_calibration(
                state.plan, state.matches, metadata, degree, robust=robust, folds=state.folds
            )

        self.panel.tasks.submit("fit", one_blas_thread(fit), self.show_fit, self.fail, key="fit")

    def show_fit(self, run: CalibrationRun) -> None:
        self.message.clear()
        self.state.run = run
        self.state.validations = {}
        stats = run.calibration.statistics
        residual = stats["residual_arcsec"]
        held_out = ", ".join(f"{d}: {rms:.2f}″" for d, rms in stats["held_out_rms_arcsec"].items())
        self.summary.setText(
            f"degree {stats['degree']} on {stats['points']} points — residual p50 "
            f"{residual['p50']:.2f}″, p95 {residual['p95']:.2f}″, p99 {residual['p99']:.2f}″, "
            f"max {residual['max']:.2f}″; camera IFoV {stats['camera_ifov_arcsec']:.1f}″, "
            f"screen IFoV {stats['screen_ifov_arcsec']:.1f}″"
            + (f". Held-out RMS by degree: {held_out}" if held_out else "")
        )
        self.pdf.show_errors(
            {"residual": run.residual_arcsec},
            stats["camera_ifov_arcsec"],
            stats["screen_ifov_arcsec"],
        )
        screen_px = stats["screen_ifov_arcsec"] / stats["camera_ifov_arcsec"]
        # the second plot on a later turn of the event loop: two plot rebuilds per turn stall it
        QTimer.singleShot(0, lambda: self.errors_2d.show_errors(run.residual_px, screen_px))
        self.panel.workbench.set_calibration(
            f"fitted, degree {stats['degree']}", calibration=run.calibration
        )
        self.completeChanged.emit()

    def isComplete(self) -> bool:  # noqa: N802
        return self.state.run is not None


class ValidationPage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel,
            "Validation on unseen patterns",
            "Never-seen targets compensated upstream, shown and acquired through the bench; the "
            "error is measured on the acquired frames (sections 5.2-5.3).",
        )
        self.points = QSpinBox(minimum=50, maximum=20000, value=1500, singleStep=250)
        self.validate_button = QPushButton("Validate")
        self.validate_button.clicked.connect(self.validate)
        self.summary = QLabel("press Validate (optional: the calibration can be saved without)")
        self.summary.setWordWrap(True)
        self.pdf = ErrorDistributionPlot("compensation error")
        row = QHBoxLayout()
        row.addWidget(QLabel("points per mode"))
        row.addWidget(self.points)
        row.addWidget(self.validate_button)
        row.addStretch(1)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(self.summary)
        layout.addWidget(self.message)
        layout.addWidget(self.pdf, 1)

    def nextId(self) -> int:  # noqa: N802 - Qt's name
        """Validating the current calibration ends here; a new one goes on to be saved."""
        return -1 if self.state.run is None else super().nextId()

    def validate(self) -> None:
        state, bench = self.state, self.panel.bench()
        calibration = state.run.calibration if state.run is not None else state.validating
        n_points = self.points.value()
        if state.session_dir is None:
            state.session_dir = default_session_dir()
        lock = self.panel.workbench.device_lock
        self.validate_button.setEnabled(False)

        def run(progress: Progress):
            results = {}
            with lock:
                for index, mode in enumerate(VALIDATION_MODES):

                    def report(done: int, total: int, name: str, index=index) -> None:
                        progress((index + done / total) / len(VALIDATION_MODES), name)

                    directory = state.session_dir / f"validation-{mode}"
                    results[mode] = validate_bench(
                        bench, calibration, mode, n_points, session_dir=directory, progress=report
                    )
            return results

        self.panel.tasks.submit(
            "validation",
            one_blas_thread(run),
            self.show_validation,
            self.validation_failed,
            key="validation",
        )

    def validation_failed(self, error: Exception) -> None:
        self.validate_button.setEnabled(True)
        self.fail(error)

    def show_validation(self, results: dict[str, ValidationRun]) -> None:
        self.validate_button.setEnabled(True)
        self.message.clear()
        self.state.validations = results
        lines = []
        for mode, result in results.items():
            e = result.statistics["error_arcsec"]
            lines.append(
                f"{mode}: {result.statistics['points']} points, p50 {e['p50']:.2f}″, p95 "
                f"{e['p95']:.2f}″, p99 {e['p99']:.2f}″, max {e['max']:.2f}″"
            )
        self.summary.setText("\n".join(lines))
        stats = next(iter(results.values())).statistics
        self.pdf.show_errors(
            {mode: result.error_arcsec for mode, result in results.items()},
            stats["camera_ifov_arcsec"],
            stats["screen_ifov_arcsec"],
        )


class SavePage(WizardPage):
    def __init__(self, panel: WizardHost):
        super().__init__(
            panel, "Save the calibration", "A JSON file with the model and its statistics."
        )
        self.path = QLineEdit()
        browse = QPushButton("Browse…")
        browse.clicked.connect(self.browse)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        row = QHBoxLayout()
        row.addWidget(self.path, 1)
        row.addWidget(browse)
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(self.summary)
        layout.addWidget(self.message)
        layout.addStretch(1)
        self.setFinalPage(True)

    def default_name(self) -> str:
        settings = self.panel.run_settings()
        seed = "" if settings["seed"] is None else f"-seed{settings['seed']}"
        return f"calibration-{settings['profile']}{seed}-{time.strftime('%Y%m%d-%H%M%S')}.json"

    def initializePage(self) -> None:  # noqa: N802
        self.path.setText(str(self.state.session_dir / self.default_name()))
        calibration = self.state.calibration()
        stats = calibration.statistics
        validated = ", ".join(
            f"{m} p99 {v['error_arcsec']['p99']:.2f}″"
            for m, v in stats.get("validation", {}).items()
        )
        self.summary.setText(
            f"degree {stats['degree']}, residual p99 {stats['residual_arcsec']['p99']:.2f}″"
            + (f"; validation {validated}" if validated else "; not validated")
        )

    def browse(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save calibration", self.path.text(), "Calibrations (*.json)"
        )
        if path:
            self.path.setText(path)

    def validatePage(self) -> bool:  # noqa: N802
        path = Path(self.path.text().strip()).expanduser()
        if path.suffix != ".json":
            self.fail("the calibration file name must end in .json")
            return False
        calibration = self.state.calibration()
        try:
            calibration.save(path)
        except OSError as error:
            self.fail(f"could not write {path}: {error}")
            return False
        self.state.saved_path = self.panel.calibration_path = path
        self.panel.workbench.set_calibration(path.name, calibration=calibration)
        self.panel.saved.emit(str(path))
        return True
