"""Python's cyclic garbage collector, run on the GUI thread only.

A collection that an allocation on a worker thread triggers may destroy Qt objects (a panel's
dropped widget, a finished dialog) on that thread. A QObject destroyed there while the GUI thread
deletes widgets deadlocks: the worker holds Qt's signal-slot mutex and waits for the GIL, the GUI
thread holds the GIL and waits for the mutex. So the automatic collector is switched off and a
timer on the GUI thread collects whenever the allocation counts pass the collector's thresholds.
"""

from __future__ import annotations

import gc

from PySide6.QtCore import QObject, QTimer

CHECK_INTERVAL_MS = 200


class GuiThreadCollector(QObject):
    """While it lives (until `stop()`), cyclic garbage is collected on the GUI thread only."""

    def __init__(self, parent: QObject | None = None, interval_ms: int = CHECK_INTERVAL_MS):
        super().__init__(parent)
        self.thresholds = gc.get_threshold()
        self.was_enabled = gc.isenabled()
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.check)
        gc.disable()
        self.timer.start()

    def check(self) -> int | None:
        """Collect the oldest generation whose count passed its threshold, as the automatic
        collector would; returns the generation collected, or None."""
        counts = gc.get_count()
        for generation in (2, 1, 0):
            if counts[generation] > self.thresholds[generation]:
                gc.collect(generation)
                return generation
        return None

    def stop(self) -> None:
        """Hand collection back to whoever had it: Python's automatic collector, or an
        enclosing GuiThreadCollector."""
        self.timer.stop()
        if self.was_enabled:
            gc.enable()
