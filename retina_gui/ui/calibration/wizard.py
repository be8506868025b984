"""The calibration wizard (paper section 5.2), one page per stage of the headless pipeline.

Start (a new calibration, or the validation of the current one) -> intrinsics -> pattern
settings (dot layout preview) -> acquisition into a session directory
(progress, live thumbnail, pause / resume / cancel; resumes an interrupted session) -> detection
and association review -> fit (degree, auto by held-out error; residual PDF/CDF and 2-D errors)
-> validation on unseen patterns through the bench (pixelic and sub-pixel) -> save. Every stage
runs in the panel's worker; the pages (`pages`) only show results, the state they share is in
`state`. Finish comes back to the start page.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QWidget, QWizard

from hardware.base import Bench
from retina_gui.core.errors import RetinaError
from retina_gui.ui.calibration.pages import (
    AcquisitionPage,
    FitPage,
    IntrinsicsPage,
    PatternPage,
    ReviewPage,
    SavePage,
    StartPage,
    ValidationPage,
    WizardPage,
)
from retina_gui.ui.calibration.state import CalibrationState, default_session_dir
from retina_gui.ui.common.current_calibration import choose_calibration, open_calibration
from retina_gui.ui.common.widgets import restore_widget_values, widget_values
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench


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
            "start": StartPage(self),
            "intrinsics": IntrinsicsPage(self),
            "patterns": PatternPage(self),
            "acquisition": AcquisitionPage(self),
            "review": ReviewPage(self),
            "fit": FitPage(self),
            "validation": ValidationPage(self),
            "save": SavePage(self),
        }
        self.page_ids = {name: self.wizard.addPage(page) for name, page in self.pages.items()}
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
        """Back to the start page with a fresh state (after Finish, which hid the wizard)."""
        self.state = CalibrationState()
        self.pages["acquisition"].session.setText(str(default_session_dir()))
        self.wizard.restart()
        self.wizard.show()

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

    def page_id(self, name: str) -> int:
        return self.page_ids[name]

    def populate(self) -> None:
        """For a screenshot: run the wizard to its fit page on the connected bench."""
        if self.workbench.bench is None:
            return
        wizard = self.wizard
        wizard.restart()
        wizard.next()  # start -> intrinsics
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
