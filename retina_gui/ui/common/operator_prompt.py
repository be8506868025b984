"""The GUI's OperatorPrompt for manual stages: "set <stage> to X mm, then confirm".

A manual stage calls the prompt from whatever thread moves it (a worker, normally). The prompt
asks on the GUI thread with a dialog and hands the operator's answer back to the waiting thread;
called on the GUI thread itself it runs the dialog directly.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from PySide6.QtCore import QEventLoop, QObject, QThread, Signal, Slot
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QLabel,
    QVBoxLayout,
    QWidget,
)


class StagePromptDialog(QDialog):
    """Asks the operator to set a manual stage and to confirm the position read on its scale."""

    def __init__(self, stage: str, target_mm: float, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle(f"Set the {stage} stage")
        self.label = QLabel(
            f"Set the <b>{stage}</b> stage to <b>{target_mm:.2f} mm</b>, then enter the position "
            "read on its scale and press OK (Cancel leaves the stage where it is)."
        )
        self.label.setWordWrap(True)
        self.position = QDoubleSpinBox()
        self.position.setRange(-10000.0, 10000.0)
        self.position.setDecimals(2)
        self.position.setSuffix(" mm")
        self.position.setValue(target_mm)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(self.label)
        layout.addWidget(self.position)
        layout.addWidget(buttons)

    def answer(self) -> float | None:
        return self.position.value() if self.result() == QDialog.DialogCode.Accepted else None


# Shows the dialog and calls back with the answer; swapped in tests to answer automatically.
Asker = Callable[[str, float, Callable[[float | None], None]], None]


class GuiOperatorPrompt(QObject):
    """Callable (stage name, target mm) -> confirmed position or None, safe from any thread."""

    _ask = Signal(str, float, object)

    def __init__(self, parent: QWidget | None = None, asker: Asker | None = None):
        super().__init__(parent)
        self.parent_widget = parent
        self.asker = asker or self._dialog_asker
        self.open_dialogs: set[StagePromptDialog] = set()
        self._ask.connect(self._on_ask)

    def __call__(self, stage: str, target_mm: float) -> float | None:
        if QThread.currentThread() is self.thread():
            return self._ask_blocking(stage, target_mm)
        done = threading.Event()
        answer: list[float | None] = [None]

        def deliver(value: float | None) -> None:
            answer[0] = value
            done.set()

        self._ask.emit(stage, float(target_mm), deliver)  # queued to the GUI thread
        done.wait()
        return answer[0]

    @Slot(str, float, object)
    def _on_ask(self, stage: str, target_mm: float, deliver: Callable) -> None:
        self.asker(stage, target_mm, deliver)

    def _ask_blocking(self, stage: str, target_mm: float) -> float | None:
        """On the GUI thread: a local event loop runs until the operator answers."""
        loop = QEventLoop()
        answer: list[float | None] = [None]
        done = threading.Event()

        def deliver(value: float | None) -> None:
            answer[0] = value
            done.set()
            loop.quit()

        self.asker(stage, target_mm, deliver)
        if not done.is_set():
            loop.exec()
        return answer[0]

    def _dialog_asker(
        self, stage: str, target_mm: float, deliver: Callable[[float | None], None]
    ) -> None:
        dialog = StagePromptDialog(stage, target_mm, self.parent_widget)
        self.open_dialogs.add(dialog)
        dialog.finished.connect(lambda _code: self.open_dialogs.discard(dialog))
        dialog.finished.connect(lambda _code: deliver(dialog.answer()))
        dialog.finished.connect(dialog.deleteLater)
        dialog.open()

    def cancel_pending(self) -> None:
        """Answer every open prompt with Cancel (at shutdown: no worker waits for an operator)."""
        for dialog in list(self.open_dialogs):
            dialog.reject()
