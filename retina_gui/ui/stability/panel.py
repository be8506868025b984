"""Stability: the thermal drift study of paper section 5.4 on the connected bench, followed live.

The current calibration is kept fixed and validated on never-seen targets every interval for the
duration (simulated time on the twin, where a day takes seconds; real time on hardware); the LoS
offset, its spread and the probe temperature are plotted as each sample arrives, and the drift
file (today's by default, the format `retina drift --out` writes) is rewritten after every sample.
When the run ends the fitted arcsec per degree C is shown and written. Stop keeps the samples;
Resume continues a stopped run from its drift file, with its settings and calibration.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.compensation.drift_file import (
    DRIFT_MODES,
    MAX_INTERVAL_S,
    DriftRecord,
    DriftSettings,
    calibration_sha256,
    calibration_temperature,
    drift_document,
    load_drift,
    todays_drift_file,
    write_drift,
)
from retina_gui.core.compensation.thermal import (
    DriftFit,
    DriftSample,
    bench_wait,
    fit_drift,
    monitor_drift,
)
from retina_gui.core.compensation.validation import MAX_POINTS, MIN_POINTS
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.lock import file_lock
from retina_gui.ui.common.current_calibration import (
    calibrate_then,
    calibration_box,
    calibration_state,
)
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.widgets import restore_widget_values, spin_box, widget_values
from retina_gui.ui.common.workers import Progress, TaskHandle, one_blas_thread
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.stability.plots import HOUR_S, DriftPlots
from retina_gui.ui.workbench import Workbench

TASK = "drift study"
MAX_DURATION_H = 10_000.0


def run_settings(duration_h: float, interval_s: float, mode: str, points: int) -> DriftSettings:
    """The drift run of `duration_h` hours sampled every `interval_s` (a sample at both ends),
    checked as `retina drift` checks its arguments; RetinaError names what it refuses."""
    samples = math.floor(duration_h * HOUR_S / interval_s + 1e-9) + 1
    settings = DriftSettings(samples, interval_s, mode, points)
    settings.check()
    return settings


def describe(settings: DriftSettings) -> str:
    """A run's settings in words."""
    every = (
        f"{settings.interval_s / HOUR_S:g} h"
        if settings.interval_s >= HOUR_S
        else (f"{settings.interval_s:g} s")
    )
    return f"{settings.samples} samples every {every}, {settings.points} {settings.mode} targets"


def fit_text(fit: DriftFit) -> str:
    """The fitted drift in words."""
    (sx, sy), (ox, oy) = fit.slope_arcsec_per_c, fit.offset_at_calibration_arcsec
    return (
        f"drift {sx:+.3f}″/°C in x, {sy:+.3f}″/°C in y; offset at the calibration's "
        f"temperature {ox:+.2f}″, {oy:+.2f}″; derivative correlation "
        f"{fit.derivative_correlation:.2f}"
    )


class StabilityPanel(Panel):
    """Duration, interval, targets and drift file -> a drift run on the bench, plotted live."""

    sampled = Signal(object)  # the samples so far (list[DriftSample])

    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.samples: list[DriftSample] = []
        self.fit: DriftFit | None = None
        self.record: DriftRecord | None = None  # the drift file's run, when it reads
        self.file_ok = False  # Start may write the drift file
        self._handle: TaskHandle | None = None
        self._scratch: tempfile.TemporaryDirectory | None = None

        calibration_group, self.calibration_label = calibration_box(self)
        left = QVBoxLayout()
        left.addWidget(calibration_group)
        left.addWidget(self._run_box())
        left.addStretch(1)
        left_widget = QWidget()
        left_widget.setLayout(left)
        left_widget.setFixedWidth(380)
        self.plots = DriftPlots()
        row = QHBoxLayout()
        row.addWidget(left_widget)
        row.addWidget(self.plots, 1)
        self.content.addLayout(row, 1)

        self.sampled.connect(self.show_samples)
        self.tasks.finished.connect(self._finished)
        workbench.calibration_changed.connect(lambda *_: self.show_state())
        workbench.bench_changed.connect(lambda _bench: self._bench_changed())
        self._default_file = str(todays_drift_file(workbench.profile or "sim"))
        self.drift_file.setText(self._default_file)
        self.read_drift_file()

    def _run_box(self) -> QGroupBox:
        self.duration = spin_box(24.0, 0.001, MAX_DURATION_H, " h", decimals=3)
        self.interval = spin_box(3600.0, 0.1, MAX_INTERVAL_S, " s", decimals=1)
        self.points = QSpinBox(minimum=MIN_POINTS, maximum=MAX_POINTS, value=300)
        self.points.setKeyboardTracking(False)
        self.mode = QComboBox()
        self.mode.addItems(DRIFT_MODES)
        for box in (self.duration, self.interval, self.points):
            box.valueChanged.connect(lambda _value: self.show_state())
        self.mode.currentIndexChanged.connect(lambda _index: self.show_state())
        self.drift_file = QLineEdit()
        self.drift_file.editingFinished.connect(self.read_drift_file)
        self.drift_file.textChanged.connect(self.drift_file.setToolTip)
        choose = QPushButton("Choose…")
        choose.clicked.connect(self.choose_drift_file)
        file_row = QHBoxLayout()
        file_row.addWidget(self.drift_file, 1)
        file_row.addWidget(choose)
        self.settings_label = QLabel()
        self.settings_label.setWordWrap(True)
        self.file_label = QLabel()
        self.file_label.setWordWrap(True)
        self.start_button = QPushButton("Start")
        self.start_button.clicked.connect(self.start)
        self.stop_button = QPushButton("Stop")
        self.stop_button.setEnabled(False)
        self.stop_button.clicked.connect(self.stop)
        self.resume_button = QPushButton("Resume")
        self.resume_button.clicked.connect(self.resume)
        buttons = QHBoxLayout()
        for button in (self.start_button, self.stop_button, self.resume_button):
            buttons.addWidget(button)
        self.status = QLabel("no run yet")
        self.status.setWordWrap(True)
        self.result = QLabel()
        self.result.setWordWrap(True)
        box = QGroupBox("Drift study")
        form = QFormLayout(box)
        form.addRow("duration", self.duration)
        form.addRow("sample interval", self.interval)
        form.addRow("targets per sample", self.points)
        form.addRow("compensation", self.mode)
        form.addRow(self.settings_label)
        form.addRow("drift file", file_row)
        form.addRow(self.file_label)
        form.addRow(buttons)
        form.addRow(self.status)
        form.addRow(self.result)
        return box

    # -- inputs ------------------------------------------------------------------------------------

    def settings(self) -> DriftSettings:
        """The run the inputs ask for; RetinaError names what `retina drift` would refuse."""
        return run_settings(
            self.duration.value(),
            self.interval.value(),
            self.mode.currentText(),
            self.points.value(),
        )

    def choose_drift_file(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Drift file", self.drift_file.text(), "Drift files (*.json)"
        )
        if path:
            self.drift_file.setText(path)
            self.read_drift_file()

    def _bench_changed(self) -> None:
        """Another bench: today's drift file of its profile, unless another file was chosen."""
        if not self.tasks.is_busy() and self.drift_file.text() == self._default_file:
            self._default_file = str(todays_drift_file(self.workbench.profile or "sim"))
            self.drift_file.setText(self._default_file)
            self.read_drift_file()
        self.show_state()

    def read_drift_file(self) -> None:
        """What the drift file holds: a run to resume or look at, nothing yet, or a refusal."""
        path = Path(self.drift_file.text().strip())
        self.record, self.file_ok = None, False
        if not self.drift_file.text().strip():
            words = "Choose a drift file to write."
        elif path.suffix.lower() != ".json":
            words = f"{path.name}: the name must end in .json (the file is written as given)."
        elif not _exists(path):
            words, self.file_ok = "A new drift file.", True
        else:
            try:
                self.record = load_drift(path)
            except (RetinaError, OSError) as error:
                words = f"Start will not replace it: {user_message(error)}"
            else:
                self.file_ok = True
                done = len(self.record.samples)
                what = "complete" if self.record.complete else "stopped"
                words = (
                    f"A {what} run of {describe(self.record.settings)}: {done} taken. Start "
                    "replaces it" + ("." if self.record.complete else "; Resume continues it.")
                )
                if not self.tasks.is_busy():
                    self._show_record(self.record)
        self.file_label.setText(words)
        self.show_state()

    def _show_record(self, record: DriftRecord) -> None:
        self.samples, self.fit = list(record.samples), None
        self.plots.show_samples(self.samples)
        calibration = self.workbench.calibration
        temperature = self._temperature(calibration)
        if record.complete and temperature is not None and len(record.samples) >= 3:
            try:
                self.fit = fit_drift(record.samples, temperature)
            except RetinaError:
                self.fit = None
        self.plots.show_fit(self.fit, temperature or 0.0)
        self.result.setText(fit_text(self.fit) if self.fit is not None else "")

    @staticmethod
    def _temperature(calibration: Any) -> float | None:
        try:
            return calibration_temperature(calibration, "") if calibration is not None else None
        except RetinaError:
            return None

    def resume_refusal(self) -> str | None:
        """Why Resume cannot continue the drift file's run, or None."""
        record, calibration = self.record, self.workbench.calibration
        if record is None or record.complete:
            return "no stopped run in the drift file"
        if calibration is None or calibration_sha256(calibration) != record.calibration_sha256:
            return (
                "the run was started with another calibration: load that calibration to resume "
                "it, or Start a new run"
            )
        return None

    def show_state(self) -> None:
        """The settings in words, the calibration's state, and the buttons that will work."""
        text, ready = calibration_state(self, "The drift study")
        calibration = self.workbench.calibration
        if calibration is not None:
            try:
                calibration_temperature(calibration, self.workbench.calibration_label)
            except RetinaError as error:
                text, ready = f"{text} REFUSED: {error}.", False
        self.calibration_label.setText(text)
        try:
            settings = self.settings()
        except RetinaError as error:
            self.settings_label.setText(f"Start will refuse these settings: {error}.")
            settings = None
        else:
            hours = (settings.samples - 1) * settings.interval_s / HOUR_S
            self.settings_label.setText(f"{describe(settings)} over {hours:g} h.")
        busy = self.tasks.is_busy()
        self.start_button.setEnabled(ready and settings is not None and self.file_ok and not busy)
        self.resume_button.setEnabled(ready and not busy and self.resume_refusal() is None)
        self.resume_button.setToolTip(self.resume_refusal() or "continue the stopped run")

    # -- the run -----------------------------------------------------------------------------------

    def start(self) -> None:
        """A new run with the inputs' settings (replacing what the drift file held)."""
        try:
            settings = self.settings()
        except RetinaError as error:
            self.banner.show_error(error)
            return
        self._run(settings, [])

    def resume(self) -> None:
        """Continue the drift file's stopped run with its settings and samples."""
        refusal = self.resume_refusal()
        if refusal is not None or self.record is None:
            self.banner.show_message(f"Resume: {refusal}.")
            return
        self._run(self.record.settings, list(self.record.samples))

    def stop(self) -> None:
        """Stop after the sample being taken (or at once while waiting); the samples are kept."""
        if self._handle is not None:
            self._handle.cancel()
            self.status.setText(f"stopping… ({len(self.samples)} samples kept)")
            self.stop_button.setEnabled(False)

    def _run(self, settings: DriftSettings, previous: list[DriftSample]) -> None:
        bench, calibration = self.workbench.bench, self.workbench.calibration
        if bench is None or calibration is None:
            self.show_state()
            return
        try:
            temperature_c = calibration_temperature(calibration, self.workbench.calibration_label)
        except RetinaError as error:
            self.banner.show_error(error)
            return
        out, lock = Path(self.drift_file.text().strip()), self.workbench.device_lock
        allow = self.workbench.allow_other_bench

        def work(progress: Progress) -> tuple[list[DriftSample], DriftFit, list[str]]:
            cancel = progress.cancel_event
            progress(len(previous) / settings.samples, f"sample {len(previous)}/{settings.samples}")
            with file_lock(out, "a drift run"), lock:
                warnings = check_calibration_bench(calibration, bench, allow)

                def keep(samples: list[DriftSample]) -> None:
                    write_drift(out, drift_document(settings, calibration, samples, warnings))
                    self.sampled.emit(list(samples))

                def report(done: int, total: int) -> None:
                    progress(done / total, f"sample {done}/{total}")

                samples = monitor_drift(
                    bench,
                    calibration,
                    settings.samples,
                    settings.interval_s,
                    wait=bench_wait(bench, cancel),
                    mode=settings.mode,
                    n_points=settings.points,
                    progress=report,
                    cancel=cancel,
                    allow_other_bench=allow,
                    on_sample=keep,
                    previous=previous,
                )
                fit = fit_drift(samples, temperature_c)
                write_drift(out, drift_document(settings, calibration, samples, warnings, fit))
            return samples, fit, warnings

        self.banner.clear()
        self.samples, self.fit = list(previous), None
        self.plots.show_samples(self.samples)
        self.plots.show_fit(None, temperature_c)
        self.result.setText("")
        verb = "resuming" if previous else "running"
        self.status.setText(f"{verb} {describe(settings)} into {out}")
        self._handle = self.tasks.submit(TASK, one_blas_thread(work), self.show_result, self.failed)
        self.stop_button.setEnabled(True)
        self.show_state()

    def show_samples(self, samples: list[DriftSample]) -> None:
        """A sample taken: the plots follow."""
        self.samples = samples
        self.plots.show_samples(samples)

    def show_result(self, result: tuple[list[DriftSample], DriftFit, list[str]]) -> None:
        samples, fit, warnings = result
        self.samples, self.fit = samples, fit
        self.plots.show_samples(samples)
        temperature = self._temperature(self.workbench.calibration)
        self.plots.show_fit(fit, temperature or 0.0)
        self.result.setText(fit_text(fit))
        self.status.setText(
            "; ".join(
                [f"{len(samples)} samples written to {self.drift_file.text()}"]
                + [f"warning: {w}" for w in warnings]
            )
        )
        self._ended()

    def failed(self, error: Exception) -> None:
        self.status.setText(
            f"stopped with {len(self.samples)} samples kept in {self.drift_file.text()}"
        )
        self._ended()
        self.tasks.failed.emit(TASK, user_message(error))

    def _finished(self, name: str, outcome: str) -> None:
        if name != TASK or outcome != "cancelled":
            return
        self.status.setText(
            f"Stopped with {len(self.samples)} samples kept in {self.drift_file.text()}. Press "
            "Resume to continue the run."
        )
        self._ended()

    def _ended(self) -> None:
        self._handle = None
        self.stop_button.setEnabled(False)
        self.read_drift_file()  # what the file now holds: Resume follows it

    # -- session and screenshot -------------------------------------------------------------------

    def _inputs(self) -> dict[str, QWidget]:
        return {
            "duration_h": self.duration,
            "interval_s": self.interval,
            "points": self.points,
            "mode": self.mode,
            "drift_file": self.drift_file,
        }

    def session_state(self) -> dict[str, Any]:
        return widget_values(self._inputs())

    def restore_session(self, state: dict[str, Any]) -> None:
        restore_widget_values(self._inputs(), state)
        self.read_drift_file()

    def populate(self) -> None:
        """For a screenshot: calibrate if needed, then a simulated day sampled every hour into a
        scratch drift file."""
        if self.workbench.bench is None:
            return
        self._scratch = tempfile.TemporaryDirectory(prefix="retina-drift-")
        self.drift_file.setText(str(Path(self._scratch.name) / "drift.json"))
        self.read_drift_file()
        self.duration.setValue(24.0)
        self.interval.setValue(HOUR_S)
        if self.workbench.calibration is not None:
            self.start()
            return
        calibrate_then(self, "fitted for the drift study", self.start)


def _exists(path: Path) -> bool:
    """Whether something is at `path`; a name the system cannot look up (too long, say) is
    something: reading it then says why."""
    try:
        return path.exists()
    except OSError:
        return True


register_panel("stability", "Stability", StabilityPanel)
