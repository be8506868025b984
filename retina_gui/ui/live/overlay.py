"""The live view's centroid overlay: the spots of the newest frame shown, detected on a thread of
its own, a detection starting at most every `interval_s`; a frame offered while one is detected
replaces any offered before it (never a queue). A panel task a detection, as before, had the
panel's progress box flash ten times a second and cost the GUI thread a task's hand-over each.
"""

from __future__ import annotations

import threading
import time

from PySide6.QtCore import QObject, Signal

from hardware.base import Frame
from retina_gui.core.imaging.centroids import detect_spots


class SpotOverlay(QObject):
    """Detects the spots of offered frames off the GUI thread; `detected(spots, frame)` and
    `failed(error)` are delivered on the thread the overlay lives in (the GUI's)."""

    detected = Signal(object, object)
    failed = Signal(object)

    def __init__(self, interval_s: float, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.interval_s = interval_s
        self._offered = threading.Condition()
        self._frame: Frame | None = None
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-overlay", daemon=True)
        self._thread.start()

    def offer(self, frame: Frame) -> None:
        """Detect the spots of `frame` next (in place of a frame offered and not started)."""
        with self._offered:
            self._frame = frame
            self._offered.notify()

    def stop(self) -> None:
        self._stopping.set()
        with self._offered:
            self._offered.notify()
        self._thread.join()

    def _wait_for_offer(self) -> bool:
        """Wait until a frame is offered: True, or False once stopping."""
        with self._offered:
            while self._frame is None and not self._stopping.is_set():
                self._offered.wait()
        return not self._stopping.is_set()

    def _run(self) -> None:
        started = -float("inf")
        while self._wait_for_offer():
            # the interval first, then the newest frame offered by then
            if self._stopping.wait(max(0.0, started + self.interval_s - time.monotonic())):
                return
            with self._offered:
                frame, self._frame = self._frame, None
            started = time.monotonic()
            try:
                spots = detect_spots(frame.data)
            except Exception as error:  # noqa: BLE001 - reported to the panel, the thread lives on
                self.failed.emit(error)
                continue
            self.detected.emit(spots, frame)
