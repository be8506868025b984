"""Tolerance analysis dialog: the lens panel's design, its mounting tolerances and a number of
Monte Carlo trials, run in a worker (progress per trial, cancellable, the finished trials kept);
histograms of the calibration residual and the compensated error over the trials beside the
nominal twin's, and the sensitivity table (which tolerance drives each figure)."""

from __future__ import annotations

import os
import tempfile
from dataclasses import fields
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.design.facility import FacilityDesign, save_design
from retina_gui.core.tolerance.analysis import METRICS, ToleranceReport, tolerance_analysis
from retina_gui.core.tolerance.tolerances import MAX_TOLERANCE, Tolerances
from retina_gui.ui.common.task_dialog import TaskDialog
from retina_gui.ui.common.workers import KeptOnCancel, Progress

TASK_NAME = "tolerance analysis"
HISTOGRAMS = (("calibration_p99_arcsec", "calibration residual p99"),
              ("compensated_p99_arcsec", "sub-pixel compensation p99"))  # fmt: skip
FIGURE_NAMES = {
    "worst_spot_rms_um": "worst RMS spot (µm)",
    "coverage": "sensor coverage",
    "calibration_p99_arcsec": 'calibration p99 (")',
    "compensated_p99_arcsec": 'compensated p99 (")',
}


class ToleranceDialog(TaskDialog):
    """A tolerance analysis of one design with one camera objective."""

    task_name = TASK_NAME

    def __init__(self, design: FacilityDesign, objective_mm: float, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle(f"Tolerance analysis: {design.name}, {objective_mm:g} mm camera")
        self.objective_mm = float(objective_mm)
        self.report: ToleranceReport | None = None
        self._folder = tempfile.TemporaryDirectory(prefix="retina-tolerance-")
        self.design_path = Path(self._folder.name) / "design.toml"
        save_design(design, self.design_path)

        self.boxes: dict[str, QDoubleSpinBox] = {}
        form = QFormLayout()
        for spec in fields(Tolerances):
            unit = spec.name.rsplit("_", 1)[-1]
            box = QDoubleSpinBox()
            box.setRange(0.0, MAX_TOLERANCE[unit])
            box.setDecimals(3)
            box.setSingleStep(0.05)
            box.setSuffix(f" {unit}")
            box.setValue(spec.default)
            self.boxes[spec.name] = box
            form.addRow(spec.name.rsplit("_", 1)[0].replace("_", " "), box)
        self.trials = QSpinBox()
        self.trials.setRange(1, 100_000)
        self.trials.setValue(20)
        self.workers = QSpinBox()
        self.workers.setRange(1, 256)
        self.workers.setValue(max(1, (os.cpu_count() or 1)))
        self.scheduler = QLineEdit()
        self.scheduler.setPlaceholderText("empty: on this machine")
        self.calibrate = QCheckBox("calibrate and validate each trial")
        self.calibrate.setChecked(True)
        form.addRow("trials", self.trials)
        form.addRow("local workers", self.workers)
        form.addRow("Dask scheduler", self.scheduler)
        form.addRow(self.calibrate)
        inputs = QGroupBox("mounting tolerances (half-widths) and trials")
        inputs.setLayout(form)
        self.start_button = QPushButton("Start")
        self.start_button.clicked.connect(self.start)
        left = QVBoxLayout()
        left.addWidget(inputs)
        left.addWidget(self.start_button)
        left.addStretch(1)

        self.plots = {}
        right = QVBoxLayout()
        for key, title in HISTOGRAMS:
            plot = pg.PlotWidget(title=title)
            plot.setLabel("bottom", "arcsec")
            plot.setLabel("left", "trials")
            self.plots[key] = plot
            right.addWidget(plot, 1)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        self.summary.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.table = QTableWidget(0, 3)
        self.table.setHorizontalHeaderLabels(["figure", "tolerance", "share of its variance"])
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        right.addWidget(self.summary)
        right.addWidget(self.table, 1)
        columns = QHBoxLayout()
        columns.addLayout(left)
        columns.addLayout(right, 1)
        layout = QVBoxLayout(self)
        layout.addLayout(columns, 1)
        layout.addWidget(self.message)
        layout.addWidget(self.progress)
        self.tasks.finished.connect(self._on_finished)
        self.resize(1100, 760)

    def tolerances(self) -> Tolerances:
        return Tolerances(**{name: box.value() for name, box in self.boxes.items()})

    def start(self) -> None:
        """Run the trials the inputs describe in the dialog's worker."""
        tolerances, trials = self.tolerances(), self.trials.value()
        workers, calibrate = self.workers.value(), self.calibrate.isChecked()
        scheduler = self.scheduler.text().strip() or None
        design, objective = self.design_path, self.objective_mm

        def analyse(progress: Progress) -> ToleranceReport | KeptOnCancel:
            cancel = progress.cancel_event
            report = tolerance_analysis(
                design,
                objective,
                trials,
                tolerances,
                calibrate=calibrate,
                scheduler=scheduler,
                workers=workers,
                progress=lambda f, m: None if cancel.is_set() else progress(f, m),
                cancel=cancel,
            )
            return KeptOnCancel(report) if report.cancelled else report

        self.start_button.setEnabled(False)
        self._say(f"Running the perfectly mounted twin and {trials} trials…")
        self.tasks.submit(TASK_NAME, analyse, self.show_report, self._on_error)

    def _on_finished(self, _name: str, _outcome: str) -> None:
        self.start_button.setEnabled(True)

    def shutdown(self) -> None:
        super().shutdown()
        self._folder.cleanup()

    def show_report(self, report: ToleranceReport) -> None:
        self.report = report
        for key, plot in self.plots.items():
            plot.clear()
            values = np.array([t.metric(key) for t in report.trials], dtype=float)
            values = values[np.isfinite(values)]
            if not len(values):
                continue
            counts, edges = np.histogram(values, bins=max(5, min(30, len(values) // 3)))
            width = float(edges[1] - edges[0]) or 0.1
            plot.addItem(
                pg.BarGraphItem(x=edges[:-1] + width / 2, height=counts, width=0.9 * width)
            )
            nominal = report.nominal.metric(key)
            if np.isfinite(nominal):
                plot.addItem(pg.InfiniteLine(nominal, pen=pg.mkPen("r", width=2)))
        lines = [
            f"{FIGURE_NAMES[name]}: median {row['p50']:.3g}, 90 % {row['p90']:.3g}, worst "
            f"{row['max']:.3g} (perfectly mounted {row['nominal']:.3g})"
            for name, row in report.summary().items()
        ]
        state = " (cancelled: the finished trials)" if report.cancelled else ""
        self.summary.setText(
            f"{len(report.trials)} trials in {report.runtime_s:.0f} s{state}; red line: the "
            "perfectly mounted twin<br>" + "<br>".join(lines)
        )
        rows = report.sensitivity()
        self.table.setRowCount(len(rows))
        for number, row in enumerate(rows):
            for column, text in enumerate(
                (FIGURE_NAMES[row["figure"]], row["tolerance"], f"{100 * row['share']:.1f} %")
            ):
                self.table.setItem(number, column, QTableWidgetItem(text))
        if not rows:
            self._say(f"The sensitivity needs at least 10 trials ({len(report.trials)} ran).")
        else:
            self._say(f"Done; the figures are {', '.join(FIGURE_NAMES[m] for m in METRICS)}.")
