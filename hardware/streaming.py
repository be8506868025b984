"""A background acquisition thread shared by camera drivers: grab, deliver, stop on loss."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from hardware.base import Frame, HardwareError


class FrameStream:
    """Calls grab() in a loop on a daemon thread and hands each Frame to on_frame, grabs starting
    on a fixed cadence of one every `min_interval_s`, as a free-running sensor's frames do: a grab
    that overran its period is followed at once by the next (the average rate stays the
    camera's), but a stall of over a period is not made up in a burst.

    A HardwareError (e.g. DeviceLostError) ends the stream; it is kept in `error` for the caller,
    who may reconnect and start again. No partial frame is ever delivered.
    """

    def __init__(
        self, grab: Callable[[], Frame], on_frame: Callable[[Frame], None], min_interval_s: float
    ) -> None:
        self._grab, self._on_frame, self._interval = grab, on_frame, min_interval_s
        self._stop = threading.Event()
        self.error: HardwareError | None = None
        self._thread = threading.Thread(target=self._run, name="camera-stream", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        due = time.monotonic()  # when the next grab is due to start
        while not self._stop.is_set():
            try:
                frame = self._grab()
            except HardwareError as error:
                self.error = error
                return
            self._on_frame(frame)
            due, now = due + self._interval, time.monotonic()
            if due < now - self._interval:  # over a period behind (a stall): on from now
                due = now
            self._stop.wait(due - now)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
