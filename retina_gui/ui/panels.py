"""The panel base class and the registry the main window builds its tabs from.

A panel module calls `register_panel(...)` at import. The main window imports every module named
in `PANEL_MODULES`; a module that does not exist yet leaves its panel "not available", and one that
fails to import is reported without taking the application down. Other modules (the calibration
wizard, the compensation panel) plug in the same way.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from PySide6.QtWidgets import QVBoxLayout, QWidget

from retina_gui.ui.common.error_reporting import ErrorBanner
from retina_gui.ui.common.workers import ProgressBox, TaskRunner
from retina_gui.ui.workbench import Workbench

log = logging.getLogger(__name__)

# Panel name -> the module that registers it, in tab order.
PANEL_MODULES: dict[str, str] = {
    "feasibility": "retina_gui.ui.feasibility.panel",
    "lenses": "retina_gui.ui.lenses.panel",
    "live": "retina_gui.ui.live.panel",
    "alignment": "retina_gui.ui.alignment.panel",
    "calibration": "retina_gui.ui.calibration.wizard",
    "compensation": "retina_gui.ui.compensation.panel",
    "campaign": "retina_gui.ui.campaign.panel",
    "stability": "retina_gui.ui.stability.panel",
}


class Panel(QWidget):
    """A tab of the main window: an error banner, the panel's content, a progress/cancel row.

    Subclasses put their widgets in `self.content` (a QVBoxLayout), run long work through
    `self.tasks`, and may override the session and screenshot hooks below.
    """

    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(parent)
        self.workbench = workbench
        self.tasks = TaskRunner(self)
        self.banner = ErrorBanner()
        self.progress = ProgressBox(self.tasks)
        self.tasks.failed.connect(lambda name, text: self.banner.show_message(f"{name}: {text}"))
        outer = QVBoxLayout(self)
        outer.addWidget(self.banner)
        self.content = QVBoxLayout()
        outer.addLayout(self.content, 1)
        outer.addWidget(self.progress)

    def session_state(self) -> dict[str, Any]:
        """What to save in a session file (JSON-serialisable)."""
        return {}

    def restore_session(self, state: dict[str, Any]) -> None:
        """Restore what `session_state` saved; ignore keys this version does not know."""

    def populate(self) -> None:
        """Start the work that fills the panel for a screenshot (results arrive via `tasks`)."""

    def shutdown(self) -> None:
        """Stop timers and streams, cancel and wait for workers (the window is closing)."""
        self.tasks.cancel_all()
        self.tasks.wait_for_done()


@dataclass(frozen=True)
class PanelSpec:
    name: str
    title: str
    factory: Callable[[Workbench], Panel]


_REGISTRY: dict[str, PanelSpec] = {}


def register_panel(name: str, title: str, factory: Callable[[Workbench], Panel]) -> None:
    """Make a panel available to the main window under `name` (a tab titled `title`)."""
    _REGISTRY[name] = PanelSpec(name, title, factory)


def load_panels() -> tuple[list[PanelSpec], dict[str, str]]:
    """Import the panel modules; the registered panels in tab order and the unavailable ones.

    The second value maps a panel name to the reason it is not available.
    """
    unavailable: dict[str, str] = {}
    for name, module in PANEL_MODULES.items():
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as error:
            if error.name != module:
                log.exception("panel %s failed to import", name)
                unavailable[name] = f"its module {module} failed to import: {error}"
                continue
            unavailable[name] = f"the {name} panel is not part of this build yet ({module})"
        except Exception as error:  # a broken plug-in must not take the application down
            log.exception("panel %s failed to import", name)
            unavailable[name] = f"its module {module} failed to import: {error}"
        else:
            if name not in _REGISTRY:
                unavailable[name] = f"{module} does not register a panel named {name!r}"
    order = list(PANEL_MODULES)
    specs = sorted(
        _REGISTRY.values(), key=lambda s: order.index(s.name) if s.name in order else len(order)
    )
    return specs, unavailable
