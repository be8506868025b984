"""Small widget helpers the panels share, and the widget values panels keep in session files."""

from __future__ import annotations

import math
from typing import Any

from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QLineEdit, QSpinBox, QWidget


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
