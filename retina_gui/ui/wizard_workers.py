"""Helpers the calibration wizard and the compensation panel share: worker wrapping, opening a
calibration file, and the widget values they keep in session files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QGroupBox,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from threadpoolctl import threadpool_limits

from retina_gui.core.calibration.calibration_file import load_calibration
from retina_gui.core.errors import RetinaError
from retina_gui.ui.panels import Panel
from retina_gui.ui.workers import Progress


def one_blas_thread(task: Callable[[Progress], Any]) -> Callable[[Progress], Any]:
    """`task` run with OpenBLAS on one thread: its spinning helper threads starve the GUI thread
    on a busy machine and make the wizard's small least-squares fits ten times slower."""

    def run(progress: Progress) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return task(progress)

    return run


def widget_values(widgets: dict[str, QWidget]) -> dict[str, Any]:
    """The values of spin boxes, combo boxes (their text) and line edits, by name."""
    values: dict[str, Any] = {}
    for name, widget in widgets.items():
        if isinstance(widget, QSpinBox | QDoubleSpinBox):
            values[name] = widget.value()
        elif isinstance(widget, QComboBox):
            values[name] = widget.currentText()
        elif isinstance(widget, QLineEdit):
            values[name] = widget.text()
    return values


def restore_widget_values(widgets: dict[str, QWidget], state: dict[str, Any]) -> None:
    """Put back what `widget_values` saved; unknown names and wrong types are ignored."""
    for name, value in state.items():
        widget = widgets.get(name)
        if isinstance(widget, QSpinBox) and isinstance(value, int):
            widget.setValue(value)
        elif isinstance(widget, QDoubleSpinBox) and isinstance(value, int | float):
            widget.setValue(float(value))
        elif isinstance(widget, QComboBox) and isinstance(value, str):
            index = widget.findText(value)
            if index >= 0:
                widget.setCurrentIndex(index)
        elif isinstance(widget, QLineEdit) and isinstance(value, str):
            widget.setText(value)


def open_calibration(panel: Panel, path: Path) -> bool:
    """Make the calibration file `path` the workbench's current one; the banner says why not."""
    try:
        calibration = load_calibration(path)
    except (RetinaError, OSError) as error:
        panel.banner.show_error(error)
        return False
    panel.workbench.set_calibration(Path(path).name, calibration=calibration)
    return True


def choose_calibration(panel: Panel) -> Path | None:
    """Ask for a calibration file and open it; the path when one was opened."""
    path, _ = QFileDialog.getOpenFileName(panel, "Open calibration", "", "Calibrations (*.json)")
    if path and open_calibration(panel, Path(path)):
        return Path(path)
    return None


def calibration_box(panel: Panel) -> tuple[QGroupBox, QLabel]:
    """The "Calibration" group of a panel that needs one: a state label and Load calibration…."""
    label = QLabel()
    label.setWordWrap(True)
    load = QPushButton("Load calibration…")
    load.clicked.connect(lambda: choose_calibration(panel))
    box = QGroupBox("Calibration")
    layout = QVBoxLayout(box)
    layout.addWidget(label)
    layout.addWidget(load)
    return box, label


def calibration_state(panel: Panel, needed_by: str) -> tuple[str, bool]:
    """What a panel that needs a calibration and a bench says of them, and whether it can run."""
    calibration, bench = panel.workbench.calibration, panel.workbench.bench
    if calibration is None:
        text = (
            "No calibration is loaded: run the Calibration wizard or load a calibration file. "
            f"{needed_by} needs one."
        )
    else:
        stats = calibration.statistics
        p99 = stats.get("residual_arcsec", {}).get("p99")
        text = f"{panel.workbench.calibration_label}: degree {stats.get('degree', '?')}" + (
            f", residual p99 {p99:.2f}″" if p99 is not None else ""
        )
    if bench is None:
        text += " No bench is connected: use Bench ▸ Connect."
    return text, calibration is not None and bench is not None
