"""Small widget helpers the panels share, and the widget values panels keep in session files."""

from __future__ import annotations

import math
from typing import Any

from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QPainter
from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QLabel, QLineEdit, QSpinBox, QWidget


def spin_box(
    value: float, low: float, high: float, suffix: str, decimals: int = 1
) -> QDoubleSpinBox:
    """A spin box that reports a value once editing is done (no signal per keystroke)."""
    box = QDoubleSpinBox()
    box.setRange(low, high)
    box.setDecimals(decimals)
    box.setSuffix(suffix)
    box.setValue(value)
    box.setKeyboardTracking(False)
    return box


class ElidedLabel(QLabel):
    """A one-line label that may be narrower than its text (a status line in a narrow window):
    the text is cut with "…" where it does not fit, never silently, and the tooltip holds it
    whole."""

    def setText(self, text: str) -> None:  # noqa: N802 - Qt's name
        super().setText(text)
        self.setToolTip(text)

    def minimumSizeHint(self) -> QSize:  # noqa: N802 - Qt's name
        return QSize(
            self.fontMetrics().horizontalAdvance("…") * 4, super().minimumSizeHint().height()
        )

    def paintEvent(self, _event) -> None:  # noqa: N802 - Qt's name
        room = self.contentsRect()
        text = self.fontMetrics().elidedText(self.text(), Qt.TextElideMode.ElideRight, room.width())
        QPainter(self).drawText(room, int(self.alignment()), text)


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
            widget.setValue(min(max(value, widget.minimum()), widget.maximum()))
        elif isinstance(widget, QDoubleSpinBox) and isinstance(value, int | float):
            if math.isfinite(value):
                widget.setValue(min(max(float(value), widget.minimum()), widget.maximum()))
        elif isinstance(widget, QComboBox) and isinstance(value, str):
            index = widget.findText(value)
            if index >= 0:
                widget.setCurrentIndex(index)
        elif isinstance(widget, QLineEdit) and isinstance(value, str):
            widget.setText(value)
