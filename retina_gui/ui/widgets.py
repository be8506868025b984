"""Small widget helpers the panels share."""

from __future__ import annotations

from PySide6.QtWidgets import QDoubleSpinBox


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
