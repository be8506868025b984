"""Helpers the calibration wizard and the compensation panel share: worker wrapping and the
widget values they keep in session files."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QLineEdit, QSpinBox, QWidget
from threadpoolctl import threadpool_limits

from retina_gui.ui.workers import Progress


def one_blas_thread(task: Callable[[Progress], Any]) -> Callable[[Progress], Any]:
    """`task` run with OpenBLAS on one thread: its spinning helper threads starve the GUI thread
    on a busy machine and make the wizard's small least-squares fits ten times slower."""

    def run(progress: Progress) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return task(progress)

    return run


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
            widget.setValue(value)
        elif isinstance(widget, QDoubleSpinBox) and isinstance(value, int | float):
            widget.setValue(float(value))
        elif isinstance(widget, QComboBox) and isinstance(value, str):
            index = widget.findText(value)
            if index >= 0:
                widget.setCurrentIndex(index)
        elif isinstance(widget, QLineEdit) and isinstance(value, str):
            widget.setText(value)
