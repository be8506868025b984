"""The twin's clock: simulated seconds that tests advance by hand, never by sleeping."""

from __future__ import annotations

import threading
import time

from hardware.base import OperationCancelledError


class SimClock:
    """Simulated time in seconds.

    In "manual" mode time moves only through advance() (a test or a grab does it); in "realtime"
    mode it also follows the wall clock, so a GUI that polls a moving stage sees it arrive. In both
    modes a blocking wait (a stage's wait(), an exposure) jumps ahead instead of sleeping.
    """

    def __init__(self, mode: str = "manual", start_s: float = 0.0) -> None:
        if mode not in ("manual", "realtime"):
            raise ValueError(f"clock mode must be 'manual' or 'realtime', got {mode!r}")
        self.mode = mode
        self._offset = start_s
        self._wall0 = time.monotonic()
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            wall = time.monotonic() - self._wall0 if self.mode == "realtime" else 0.0
            return self._offset + wall

    def advance(self, seconds: float) -> None:
        """Move simulated time forward (a day of thermal drift takes no real time)."""
        if seconds < 0:
            raise ValueError(f"the clock only moves forward; got {seconds} s")
        with self._lock:
            self._offset += seconds

    def advance_to(self, when_s: float) -> None:
        self.advance(max(0.0, when_s - self.now()))

    def wait(self, seconds: float, cancel: threading.Event | None = None) -> None:
        """A bench's wait (Bench.wait): simulated time jumps ahead, no real time passes;
        OperationCancelledError when `cancel` is set, as on hardware."""
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError("cancelled while waiting on the bench")
        self.advance(max(0.0, seconds))
