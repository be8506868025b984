"""The calibration wizard (paper section 5.2), one page per stage of the headless pipeline.

Intrinsics -> pattern settings (dot layout preview) -> acquisition into a session directory
(progress, live thumbnail, pause / resume / cancel; resumes an interrupted session) -> detection
and association review -> fit (degree, auto by held-out error; residual PDF/CDF and 2-D errors)
-> validation on unseen patterns through the bench (pixelic and sub-pixel) -> save. Every stage
runs in the panel's worker; the pages only show results.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QStandardPaths, Qt, QTimer, Signal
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
    QWidget,
    QWizard,
    QWizardPage,
)

from hardware.base import Bench, CameraIntrinsics, HardwareError
from retina_gui.core.calibration.acquisition import MANIFEST, Capture, acquire, auto_expose
from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics
from retina_gui.core.calibration.patterns import DotPattern, predicted_camera_px, visible_region
from retina_gui.core.calibration.pipeline import (
    CalibrationPlan,
    CalibrationRun,
    Matches,
    PatternSettings,
    bench_metadata,
    calibration_dot_patterns,
    fit_calibration,
    match_plan,
    plan_calibration,
)
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.calibration.validation import ValidationRun, validate_bench
from retina_gui.core.errors import RetinaError
from retina_gui.ui.error_reporting import user_message
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.wizard_plots import (
    ErrorDistributionPlot,
    FrameView,
    PixelErrorPlot,
    Thumbnail,
    make_thumbnail,
)
from retina_gui.ui.wizard_workers import (
    choose_calibration,
    one_blas_thread,
    open_calibration,
    restore_widget_values,
    widget_values,
)
from retina_gui.ui.workbench import Workbench
from retina_gui.ui.workers import Progress, debouncer

DEGREES = range(1, 8)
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


def default_session_dir() -> Path:
    base = Path(QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation))
    return base / "calibration-sessions" / time.strftime("session-%Y%m%d-%H%M%S")


class CalibrationState:
    """What the wizard has gathered so far (plain data, filled page by page)."""

    def __init__(self) -> None:
        self.intrinsics: CameraIntrinsics | None = None  # None: the bench camera's preset
        self.intrinsics_source = "camera preset"
        self.settings = PatternSettings()
        self.held_out_fraction = 0.2
        self.session_dir: Path | None = None
        self.plan: CalibrationPlan | None = None
        self.captures: list[Capture] = []
        self.acquired_this_run = 0
        self.loaded_from_session = 0
        self.matches: Matches | None = None
        self.run: CalibrationRun | None = None
        self.validations: dict[str, ValidationRun] = {}
        self.saved_path: Path | None = None

    @property
    def folds(self) -> int:
        return max(2, round(1 / self.held_out_fraction))

    def calibration(self) -> Calibration | None:
        """The fitted calibration, with the validation statistics when there are some."""
        if self.run is None:
            return None
        calibration = self.run.calibration
        if not self.validations:
            return calibration
        statistics = dict(calibration.statistics)
        statistics["validation"] = {m: v.statistics for m, v in self.validations.items()}
        return dataclasses.replace(calibration, statistics=statistics)


def frame_path(session_dir: Path, job_name: str) -> Path:
    return session_dir / f"{job_name}.frame.npz"


def read_frame(session_dir: Path, job_name: str) -> np.ndarray | None:
    """The camera frame the acquisition saved for a job, when there is one."""
    path = frame_path(session_dir, job_name)
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        return data["data"]


def session_exposure_us(session_dir: Path) -> float | None:
    """The exposure an earlier, interrupted acquisition in `session_dir` used (to resume it)."""
    path = session_dir / MANIFEST
    if not path.exists():
        return None
    try:
        return float(json.loads(path.read_text())["settings"]["exposure_us"])
    except (ValueError, KeyError, TypeError):
        raise RetinaError(
            f"{path} is not a readable acquisition manifest; choose a new session directory"
        ) from None


class WizardPage(QWizardPage):
    """A page that reaches the shared state, the bench and the panel's worker."""

    def __init__(self, panel: CalibrationPanel, title: str, subtitle: str = ""):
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


class IntrinsicsPage(WizardPage):
    def __init__(self, panel: CalibrationPanel):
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
    def __init__(self, panel: CalibrationPanel):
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
            box.valueChanged.connect(lambda *_: self.refresh_later.start())

    def settings(self) -> PatternSettings:
        return dataclasses.replace(
            self.state.settings,
            step_px=self.step.value(),
            split=self.split.value() or None,
            copies=self.copies.value(),
        )

    def initializePage(self) -> None:  # noqa: N802
        self.refresh()

    def refresh(self) -> None:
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

    def __init__(self, panel: CalibrationPanel):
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
                exposure = session_exposure_us(session)
                progress(0.0, "exposure")
                if exposure is None:
                    exposure = auto_expose(bench, plan.jobs[0].frame)
                else:
                    bench.camera.set_exposure(exposure)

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
    def __init__(self, panel: CalibrationPanel):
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
    def __init__(self, panel: CalibrationPanel):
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
                metadata = bench_metadata(bench, settings["profile"], settings["seed"])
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
    def __init__(self, panel: CalibrationPanel):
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

    def validate(self) -> None:
        state, bench = self.state, self.panel.bench()
        calibration, n_points = state.run.calibration, self.points.value()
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
    def __init__(self, panel: CalibrationPanel):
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


class CalibrationPanel(Panel):
    """The calibration tab: the wizard embedded, plus loading an existing calibration file."""

    saved = Signal(str)

    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.state = CalibrationState()
        self.calibration_path: Path | None = None  # the file saved or loaded last
        self.no_bench = QLabel("No bench is connected: use Bench ▸ Connect, then calibrate.")
        load = QPushButton("Load calibration file…")
        load.clicked.connect(self.choose_calibration)
        self.current = QLabel()
        top = QHBoxLayout()
        top.addWidget(self.no_bench)
        top.addWidget(self.current, 1)
        top.addWidget(load)
        self.content.addLayout(top)
        self.wizard = QWizard()
        self.wizard.setWindowFlags(Qt.WindowType.Widget)
        self.wizard.setWizardStyle(QWizard.WizardStyle.ClassicStyle)
        self.wizard.setOption(QWizard.WizardOption.NoCancelButton, True)
        self.pages: dict[str, WizardPage] = {
            "intrinsics": IntrinsicsPage(self),
            "patterns": PatternPage(self),
            "acquisition": AcquisitionPage(self),
            "review": ReviewPage(self),
            "fit": FitPage(self),
            "validation": ValidationPage(self),
            "save": SavePage(self),
        }
        for page in self.pages.values():
            self.wizard.addPage(page)
        self.wizard.finished.connect(lambda _result: self.restart())
        self.content.addWidget(self.wizard, 1)
        workbench.bench_changed.connect(lambda _bench: self.follow_bench())
        workbench.calibration_changed.connect(lambda *_: self.show_current())
        self.follow_bench()
        self.show_current()

    def bench(self) -> Bench:
        bench = self.workbench.bench
        if bench is None:
            raise RetinaError("no bench is connected: use Bench ▸ Connect first")
        return bench

    def run_settings(self) -> dict[str, Any]:
        """The bench profile and seed recorded with the acquisition and the calibration."""
        return {"profile": self.workbench.profile or "sim", "seed": self.workbench.seed}

    def follow_bench(self) -> None:
        connected = self.workbench.bench is not None
        self.no_bench.setVisible(not connected)
        self.wizard.setEnabled(connected)
        if connected and self.wizard.currentId() == -1:
            self.wizard.restart()

    def restart(self) -> None:
        """Back to the first page with a fresh state (after Finish)."""
        self.state = CalibrationState()
        self.pages["acquisition"].session.setText(str(default_session_dir()))
        self.wizard.restart()

    def show_current(self) -> None:
        label = self.workbench.calibration_label
        self.current.setText(f"current calibration: {label}" if label else "no calibration yet")

    def choose_calibration(self) -> None:
        self.calibration_path = choose_calibration(self) or self.calibration_path

    def load_calibration(self, path: Path) -> None:
        if open_calibration(self, path):
            self.calibration_path = path

    def session_widgets(self) -> dict[str, QWidget]:
        patterns, fit = self.pages["patterns"], self.pages["fit"]
        return {
            "step_px": patterns.step,
            "split": patterns.split,
            "copies": patterns.copies,
            "held_out_fraction": patterns.held_out,
            "degree": fit.degree,
            "robust": fit.robust,
            "validation_points": self.pages["validation"].points,
        }

    def session_state(self) -> dict[str, Any]:
        state = widget_values(self.session_widgets())
        if self.calibration_path is not None:
            state["calibration_file"] = str(self.calibration_path)
        return state

    def restore_session(self, state: dict[str, Any]) -> None:
        """The wizard's inputs, and the calibration file of the session when it still exists."""
        restore_widget_values(self.session_widgets(), state)
        path = state.get("calibration_file")
        if isinstance(path, str) and Path(path).is_file():
            self.load_calibration(Path(path))

    def page(self, name: str) -> WizardPage:
        return self.pages[name]

    def populate(self) -> None:
        """For a screenshot: run the wizard to its fit page on the connected bench."""
        if self.workbench.bench is None:
            return
        wizard = self.wizard
        wizard.restart()
        wizard.next()  # intrinsics -> patterns
        wizard.next()  # patterns -> acquisition
        acquisition = self.pages["acquisition"]
        acquisition.session.setText(str(default_session_dir()))

        def advance(name: str, outcome: str) -> None:
            if outcome != "done" or name == "fit":
                self.tasks.finished.disconnect(advance)
            elif name in ("acquisition", "association"):
                wizard.next()  # -> review, then -> fit (which starts the fit)

        self.tasks.finished.connect(advance)
        acquisition.start()

    def shutdown(self) -> None:
        self.pages["acquisition"].cancel()
        super().shutdown()


register_panel("calibration", "Calibration", CalibrationPanel)
