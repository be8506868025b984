"""A dialog whose long work runs in a worker: its task runner and progress box (with Cancel), a
message line that says what happened, and a shutdown that waits for the worker."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialog, QLabel, QWidget

from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.workers import ProgressBox, TaskRunner

ERROR_STYLE = "color:#b00;"


class TaskDialog(QDialog):
    """Subclasses lay out `message` and `progress`, and name their work in `task_name`."""

    task_name = "task"

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.tasks = TaskRunner(self)
        self.progress = ProgressBox(self.tasks)
        self.message = QLabel()
        self.message.setWordWrap(True)
        self.message.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)

    def _say(self, text: str, error: bool = False) -> None:
        self.message.setStyleSheet(ERROR_STYLE if error else "")
        self.message.setText(text)

    def _on_error(self, error: Exception) -> None:
        self._say(f"The {self.task_name} failed: {user_message(error)}", error=True)

    def shutdown(self) -> None:
        """Cancel the running work and wait for its worker (the application is closing)."""
        self.tasks.cancel_all()
        self.tasks.wait_for_done()
