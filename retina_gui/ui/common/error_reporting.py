"""How errors reach the user: a readable message with what to do, never a traceback."""

from __future__ import annotations

import logging
import sys
from types import TracebackType

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication, QHBoxLayout, QLabel, QMessageBox, QPushButton, QWidget

from hardware.base import HardwareError
from retina_gui.core.errors import RetinaError

log = logging.getLogger("retina_gui")


def user_message(error: BaseException) -> str:
    """The text shown for `error`: our own errors already say what to do; others get advice."""
    if isinstance(error, (RetinaError, HardwareError)):
        return str(error)
    if isinstance(error, OSError):
        where = f" ({error.filename})" if error.filename else ""
        return f"{error.strerror or error}{where}. Check the path, the permissions and free space."
    return (
        f"Unexpected {type(error).__name__}: {error}. The details are in the log; "
        "retry the action, and report it if it happens again."
    )


_OPEN_BOXES: set[QMessageBox] = set()  # parentless boxes live until they are closed


def show_error(parent: QWidget | None, title: str, error: BaseException | str) -> None:
    """A non-blocking message box (tests and long runs never hang on it)."""
    text = error if isinstance(error, str) else user_message(error)
    box = QMessageBox(QMessageBox.Icon.Warning, title, text, QMessageBox.StandardButton.Ok, parent)
    box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
    if parent is None:
        _OPEN_BOXES.add(box)
        box.finished.connect(lambda _result: _OPEN_BOXES.discard(box))
    box.open()


def install_excepthook() -> None:
    """Log uncaught exceptions with their traceback and show the user a readable message."""

    def hook(kind: type[BaseException], error: BaseException, tb: TracebackType | None) -> None:
        if issubclass(kind, KeyboardInterrupt):
            sys.__excepthook__(kind, error, tb)
            return
        log.error("uncaught exception", exc_info=(kind, error, tb))
        if QApplication.instance() is not None:
            # Deferred: the hook may run in the middle of a paint or a slot.
            QTimer.singleShot(0, lambda: show_error(None, "RETINA workbench", error))

    sys.excepthook = hook


class ErrorBanner(QWidget):
    """An inline, dismissible message at the top of a panel."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.label = QLabel()
        self.label.setWordWrap(True)
        self.label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        close = QPushButton("Dismiss")
        close.clicked.connect(self.hide)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(6, 4, 6, 4)
        layout.addWidget(self.label, 1)
        layout.addWidget(close)
        self.setStyleSheet("background:#fde2e1; color:#7a1411;")
        self.setAutoFillBackground(True)
        self.hide()

    def show_message(self, text: str) -> None:
        log.warning("%s", text)
        self.label.setText(text)
        self.show()

    def show_error(self, error: BaseException) -> None:
        self.show_message(user_message(error))

    def clear(self) -> None:
        """Hide the message: what it said no longer holds (a new run started)."""
        self.label.clear()
        self.hide()

    @property
    def text(self) -> str:
        return "" if self.isHidden() else self.label.text()
