"""The main window: one tab per registered panel, the bench status bar, the menus, the session."""

from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtCore import QSettings, QStandardPaths
from PySide6.QtGui import QAction, QCloseEvent
from PySide6.QtWidgets import (
    QFileDialog,
    QInputDialog,
    QMainWindow,
    QMessageBox,
    QTabWidget,
    QWidget,
)

from hardware.base import Bench
from retina_gui import __version__
from retina_gui.ui.common.error_reporting import show_error
from retina_gui.ui.common.operator_prompt import GuiOperatorPrompt
from retina_gui.ui.common.workers import ProgressBox, TaskRunner
from retina_gui.ui.panels import Panel, load_panels
from retina_gui.ui.session import Session, check_panel_inputs, load_session, save_session
from retina_gui.ui.status_bar import BenchStatus
from retina_gui.ui.workbench import Workbench

log = logging.getLogger(__name__)

MAX_RECENT = 8
PROFILE_FILE = "Profile file…"  # the last entry of Bench ▸ Choose profile: any .toml path

FIGURES_OF_MERIT = """<h3>RETINA figures of merit (the design paper)</h3>
<ul>
<li>Camera FoV served: 4° to 22° (section 3)</li>
<li>OLED microdisplay: 1920 × 1200 px, 9.6 µm pitch, 18.7 × 11.75 mm (section 3)</li>
<li>Rail: screen-to-collimator length ≤ 850 mm, stage gaps ≥ 100 mm (section 4.2)</li>
<li>Final design: relay 3 lenses, f<sub>r</sub> = 82.8 mm; collimator 2 lenses,
f<sub>c</sub> = 86.8 mm; lens radii 1" (section 4.3)</li>
<li>Spot RMS radius at f/2.8 ≤ 17.6 µm over the field (section 4.3, final design table)</li>
<li>Calibration post-fit residuals: &gt; 99 % of points below 5 arcsec (section 5.2)</li>
<li>Compensation with the sub-pixel three-pixel split: 99 % below 8 arcsec (section 5.3)</li>
</ul>"""


def app_data_dir() -> Path:
    return Path(QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation))


class MainWindow(QMainWindow):
    """The workbench window. `MainWindow(bench=load_bench("sim", seed=1))` is all a test needs;
    with `bench=None` nothing is connected until Bench ▸ Connect."""

    def __init__(
        self,
        bench: Bench | None = None,
        profile: str = "",
        seed: int | None = None,
        settings: QSettings | None = None,
        log_dir: Path | None = None,
        parent: QWidget | None = None,
    ):
        super().__init__(parent)
        self.setWindowTitle("RETINA workbench")
        self.settings = settings or QSettings("RETINA", "workbench")
        self.workbench = Workbench(bench, profile, seed, log_dir, parent=self)
        self.operator_prompt = GuiOperatorPrompt(self)
        self.tasks = TaskRunner(self)
        self.tasks.failed.connect(lambda name, text: show_error(self, name, text))

        self.tabs = QTabWidget()
        self.setCentralWidget(self.tabs)
        self.panels: dict[str, Panel] = {}
        specs, self.unavailable_panels = load_panels()
        for spec in specs:
            try:
                panel = spec.factory(self.workbench)
            except Exception as error:  # one broken panel must not take the window down
                log.exception("panel %s failed to build", spec.name)
                self.unavailable_panels[spec.name] = f"it failed to start: {error}"
                continue
            self.panels[spec.name] = panel
            self.tabs.addTab(panel, spec.title)

        self.status = BenchStatus(self.workbench)
        self.statusBar().addWidget(self.status, 1)
        self.statusBar().addPermanentWidget(ProgressBox(self.tasks))
        self._build_menus()

    # -- panels ----------------------------------------------------------------------------------

    def show_panel(self, name: str) -> Panel:
        """Bring the panel `name` to the front; RetinaError-style message when it is unavailable."""
        if name not in self.panels:
            reason = self.unavailable_panels.get(name, "no panel has that name")
            known = ", ".join(self.panels) or "none"
            raise KeyError(f"panel {name!r} is not available: {reason}. Available panels: {known}")
        self.tabs.setCurrentWidget(self.panels[name])
        return self.panels[name]

    def current_panel_name(self) -> str:
        for name, panel in self.panels.items():
            if panel is self.tabs.currentWidget():
                return name
        return ""

    # -- menus -----------------------------------------------------------------------------------

    def _build_menus(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        self._action(file_menu, "&Open session…", self.choose_session_to_open, "Ctrl+O")
        self._action(file_menu, "&Save session…", self.choose_session_to_save, "Ctrl+S")
        self.recent_menu = file_menu.addMenu("Open &recent")
        self._fill_recent_menu()
        file_menu.addSeparator()
        self._action(file_menu, "&Quit", self.close, "Ctrl+Q")

        bench_menu = self.menuBar().addMenu("&Bench")
        self._action(bench_menu, "Choose &profile…", self.choose_profile)
        self._action(bench_menu, "&Connect", lambda: self.connect_bench(self.workbench.profile))
        self._action(bench_menu, "&Disconnect", self.disconnect_bench)
        self._action(bench_menu, "&Self-test", self.self_test)

        help_menu = self.menuBar().addMenu("&Help")
        self._action(help_menu, "&About", self.about)
        self._action(help_menu, "Paper's &figures of merit", self.figures_of_merit)

    def _action(self, menu, text: str, slot, shortcut: str = "") -> QAction:
        action = QAction(text, self)
        if shortcut:
            action.setShortcut(shortcut)
        action.triggered.connect(lambda _checked=False: slot())
        menu.addAction(action)
        return action

    def about(self) -> None:
        QMessageBox.about(
            self,
            "About the RETINA workbench",
            f"RETINA workbench {__version__}: design, alignment, calibration and HIL driving of "
            "an optical facility for space cameras.",
        )

    def figures_of_merit(self) -> None:
        box = QMessageBox(QMessageBox.Icon.Information, "Figures of merit", FIGURES_OF_MERIT)
        box.setParent(self, box.windowFlags())
        box.open()

    # -- bench -----------------------------------------------------------------------------------

    def choose_profile(self) -> None:
        from hardware.config import shipped_names

        profiles = [*shipped_names("benches"), PROFILE_FILE]
        profile = self.workbench.profile
        current = profiles.index(profile) if profile in profiles else 0
        profile, ok = QInputDialog.getItem(self, "Bench", "Profile:", profiles, current, False)
        if ok and profile == PROFILE_FILE:
            profile, _ = QFileDialog.getOpenFileName(
                self, "Bench profile", "", "Bench profiles (*.toml)"
            )
        if ok and profile:
            self.connect_bench(profile)

    def connect_bench(
        self, profile: str, seed: int | None = None, stages_mm: dict[str, float] | None = None
    ) -> None:
        """Open the bench `profile` in a worker; the panels follow when it is connected.
        `stages_mm` puts the stages back where a simulated bench had them (a self-test)."""
        from hardware.profile import load_bench

        profile = profile or "sim"
        seed = self.workbench.seed if seed is None else seed
        prompt = self.operator_prompt

        def connect(progress):
            progress(0.1, f"opening {profile}")
            bench = load_bench(profile, seed=seed, operator=prompt)
            for name, position_mm in (stages_mm or {}).items():
                if name in bench.stages:
                    progress(0.5, f"{name} stage back to {position_mm:.2f} mm")
                    bench.stages[name].move_to(position_mm)
                    bench.stages[name].wait()
            return bench

        self.tasks.submit(
            f"connect {profile}",
            connect,
            lambda bench: self._release(self.workbench.set_bench(bench, profile, seed)),
            key="connect",
        )

    def disconnect_bench(self) -> None:
        self._release(self.workbench.set_bench(None))

    def _release(self, bench: Bench | None) -> None:
        """Close a bench the workbench no longer uses, in a worker."""
        if bench is not None:
            self.tasks.submit(f"close {bench.name}", lambda _progress: bench.close())

    def self_test(self) -> None:
        """Exercise every device of the profile (hardware.selftest) in a worker, then reconnect.

        The bench is released first: the self-test opens each device on its own.
        """
        from hardware.selftest import run_selftest

        profile = self.workbench.profile or "sim"
        seed, prompt = self.workbench.seed, self.operator_prompt
        bench = self.workbench.set_bench(None, profile, seed)

        def test(_progress) -> tuple[dict, dict[str, float]]:
            stages_mm = {}  # real stages stay where they are; a simulated bench is rebuilt
            if bench is not None:
                if bench.settings.get("simulated"):
                    stages_mm = {n: s.position_mm for n, s in bench.stages.items()}
                bench.close()
            return run_selftest(profile, seed, prompt), stages_mm

        def report(outcome: tuple[dict, dict[str, float]]) -> None:
            result, stages_mm = outcome
            self.workbench.record("self_test", result=result)
            self.show_self_test(result)
            self.connect_bench(profile, seed, stages_mm)

        self.tasks.submit("self-test", test, report)

    def show_self_test(self, result: dict) -> None:
        lines = [result.get("error", "")] if "error" in result else []
        for device, entry in result.get("devices", {}).items():
            verdict = "ok" if entry["ok"] else f"FAILED: {entry['error']}"
            lines.append(f"{device} ({entry.get('driver', '?')}): {verdict}")
        title = "Self-test passed" if result["ok"] else "Self-test found problems"
        icon = QMessageBox.Icon.Information if result["ok"] else QMessageBox.Icon.Warning
        self.self_test_box = QMessageBox(
            icon, title, "\n".join(lines), QMessageBox.StandardButton.Ok, self
        )
        self.self_test_box.open()

    # -- sessions --------------------------------------------------------------------------------

    def session(self) -> Session:
        return Session(
            profile=self.workbench.profile or "sim",
            seed=self.workbench.seed,
            current_panel=self.current_panel_name(),
            panels={name: panel.session_state() for name, panel in self.panels.items()},
        )

    def save_session(self, path: Path) -> None:
        save_session(path, self.session())
        self._remember_recent(path)

    def open_session(self, path: Path) -> None:
        """Restore the panels' inputs and the current tab from a session file."""
        session = load_session(path)
        saved = {name: panel.session_state() for name, panel in self.panels.items()}
        check_panel_inputs(path, session, saved)
        for name, state in session.panels.items():
            if name in self.panels:
                self.panels[name].restore_session(state)
        if session.current_panel in self.panels:
            self.tabs.setCurrentWidget(self.panels[session.current_panel])
        self._remember_recent(path)

    def choose_session_to_open(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open session", "", "Sessions (*.json)")
        if path:
            try:
                self.open_session(Path(path))
            except (ValueError, OSError) as error:
                show_error(self, "Open session", error)

    def choose_session_to_save(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save session", "session.json", "Sessions (*.json)"
        )
        if path:
            try:
                self.save_session(Path(path))
            except OSError as error:
                show_error(self, "Save session", error)

    def recent_sessions(self) -> list[str]:
        value = self.settings.value("recent_sessions", [])
        return [value] if isinstance(value, str) else list(value or [])

    def _remember_recent(self, path: Path) -> None:
        recent = [str(path)] + [p for p in self.recent_sessions() if p != str(path)]
        self.settings.setValue("recent_sessions", recent[:MAX_RECENT])
        self._fill_recent_menu()

    def _fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        recent = self.recent_sessions()
        for path in recent:
            self._action(self.recent_menu, path, lambda p=path: self._open_recent(Path(p)))
        self.recent_menu.setEnabled(bool(recent))

    def _open_recent(self, path: Path) -> None:
        try:
            self.open_session(path)
        except (ValueError, OSError) as error:
            show_error(self, "Open recent session", error)

    # -- layout and shutdown ---------------------------------------------------------------------

    def last_session_path(self) -> Path:
        return app_data_dir() / "last-session.json"

    def restore_layout(self) -> None:
        """Restore the window geometry, the dock/toolbar state and the last session."""
        geometry = self.settings.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        elif self.screen() is not None:
            # first start: most of the screen, so every panel's plots and readouts fit
            available = self.screen().availableGeometry()
            self.resize(int(available.width() * 0.85), int(available.height() * 0.85))
        state = self.settings.value("window/state")
        if state is not None:
            self.restoreState(state)
        last = self.last_session_path()
        if last.exists():
            try:
                self.open_session(last)
            except (ValueError, OSError) as error:
                self.statusBar().showMessage(f"last session not restored: {error}", 10000)

    def save_layout(self) -> None:
        self.settings.setValue("window/geometry", self.saveGeometry())
        self.settings.setValue("window/state", self.saveState())
        try:
            save_session(self.last_session_path(), self.session())
        except OSError as error:
            log.warning("last session not saved: %s", error)

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt's name)
        self.save_layout()
        self.shutdown()
        super().closeEvent(event)

    def shutdown(self) -> None:
        """Stop every panel's work and release the bench (idempotent)."""
        self.status.stop()
        self.operator_prompt.cancel_pending()
        for panel in self.panels.values():
            panel.shutdown()
        self.tasks.cancel_all()
        self.tasks.wait_for_done()
        self.workbench.close()
