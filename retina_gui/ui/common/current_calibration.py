"""The current calibration, for the panels that need one (compensation, campaign) and the wizard:
opening a calibration file, the group that shows and changes it (with the health check and the
choice to allow another camera or display), the text of its state against the connected bench,
and fitting one for a screenshot."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import QSignalBlocker
from PySide6.QtWidgets import (
    QCheckBox,
    QFileDialog,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
)

from retina_gui.core.calibration.bench_match import OtherBenchError, check_calibration_bench
from retina_gui.core.calibration.calibration_file import load_calibration
from retina_gui.core.compensation.health import HealthCheck, check_health
from retina_gui.core.errors import RetinaError
from retina_gui.ui.common.workers import Progress, one_blas_thread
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
    label.setMinimumHeight(label.fontMetrics().lineSpacing() * 3)  # never squeezed to a line
    load = QPushButton("Load calibration…")
    load.clicked.connect(lambda: choose_calibration(panel))
    check = QPushButton("Check on the bench")
    check.setToolTip(
        "a quick validation: never-seen targets shown and measured, against the calibration's "
        "own residual (campaigns run it before they start)"
    )
    check.clicked.connect(lambda: check_calibration_health(panel, label))
    allow = QCheckBox("Allow another camera or display")
    allow.setToolTip("for cross-bench studies: the compensation will not fit this bench")
    allow.toggled.connect(panel.workbench.set_allow_other_bench)

    def follow() -> None:
        with QSignalBlocker(allow):
            allow.setChecked(panel.workbench.allow_other_bench)

    panel.workbench.calibration_changed.connect(lambda *_: follow())
    box = QGroupBox("Calibration")
    layout = QVBoxLayout(box)
    layout.addWidget(label)
    buttons = QHBoxLayout()
    buttons.addWidget(load)
    buttons.addWidget(check)
    layout.addLayout(buttons)
    layout.addWidget(allow)
    return box, label


def calibrate_then(panel: Panel, label: str, then: Callable[[], None]) -> None:
    """Fit a calibration of the connected bench in the panel's worker, make it current under
    `label`, then call `then` (a panel's screenshot needs a calibration to show anything)."""
    from retina_gui.core.calibration.pipeline import calibrate_bench

    bench, lock = panel.workbench.bench, panel.workbench.device_lock
    profile = panel.workbench.profile or "sim"

    def calibrate(_progress: Progress):
        with lock:
            return calibrate_bench(bench, profile)

    def calibrated(run) -> None:
        panel.workbench.set_calibration(label, calibration=run.calibration)
        then()

    panel.tasks.submit("calibration", one_blas_thread(calibrate), calibrated)


def check_calibration_health(panel: Panel, label: QLabel) -> None:
    """Run the calibration health check in the panel's worker; its verdict joins the label."""
    calibration, bench = panel.workbench.calibration, panel.workbench.bench
    if calibration is None or bench is None:
        panel.banner.show_message("Load a calibration and connect a bench, then check it.")
        return
    lock = panel.workbench.device_lock

    def run(progress: Progress) -> HealthCheck:
        progress(0.1, "never-seen targets on the display")
        with lock:
            return check_health(bench, calibration, cancel=progress.cancel_event)

    def show(result: HealthCheck) -> None:
        panel.workbench.record("calibration_health", **result.as_dict())
        label.setText(f"{label.text()} {result.message[0].upper()}{result.message[1:]}.")
        if not result.ok:
            panel.banner.show_message(result.message)

    panel.tasks.submit("calibration health check", run, show)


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
