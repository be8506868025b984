"""The current calibration, for the panels that need one (compensation, campaign) and the wizard:
opening a calibration file, the group that shows and changes it, and the text of its state."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSignalBlocker
from PySide6.QtWidgets import (
    QCheckBox,
    QFileDialog,
    QGroupBox,
    QLabel,
    QPushButton,
    QVBoxLayout,
)

from retina_gui.core.calibration.bench_match import OtherBenchError, check_calibration_bench
from retina_gui.core.calibration.calibration_file import load_calibration
from retina_gui.core.errors import RetinaError
from retina_gui.ui.panels import Panel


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
    """The "Calibration" group of a panel that needs one: a state label, Load calibration… and
    the workbench-wide choice to allow a calibration of another camera or display."""
    label = QLabel()
    label.setWordWrap(True)
    load = QPushButton("Load calibration…")
    load.clicked.connect(lambda: choose_calibration(panel))
    allow = QCheckBox("Allow a calibration of another camera or display")
    allow.setToolTip("for cross-bench studies: the compensation will not fit this bench")
    allow.toggled.connect(panel.workbench.set_allow_other_bench)

    def follow() -> None:
        with QSignalBlocker(allow):
            allow.setChecked(panel.workbench.allow_other_bench)

    panel.workbench.calibration_changed.connect(lambda *_: follow())
    box = QGroupBox("Calibration")
    layout = QVBoxLayout(box)
    layout.addWidget(label)
    layout.addWidget(load)
    layout.addWidget(allow)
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
        return text + " No bench is connected: use Bench ▸ Connect.", False
    if calibration is None:
        return text, False
    try:  # on the GUI thread: no stage is queried (the runs check the stages in their worker)
        allow = panel.workbench.allow_other_bench
        warnings = check_calibration_bench(calibration, bench, allow, read_stages=False)
    except OtherBenchError as error:
        return f"{text}. REFUSED: {error}.", False
    return "".join([text, *(f". WARNING: {w}." for w in warnings)]), True
