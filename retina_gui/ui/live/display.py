"""Live frames made ready for display off the GUI thread, in reused buffers, newest wins.

A camera frame (2048x1536 uint16 on the twin) is far larger than the view shows it: the display
image is its maxima over `factor` x `factor` blocks (a one-pixel spot stays as bright as it is, a
saturated pixel stays marked), at about the view's own pixel size, in the frame's dtype. Levels
and the saturation mask are computed with it. A `DisplayPipeline` thread prepares the newest
camera frame of a `FrameMailbox` into three reused buffers: the one on show, the newest ready one,
and the one being written; a frame that arrives while another is being prepared replaces it.
The 8-bit image the view paints (the levels applied as pyqtgraph applies them) is made there too,
not on the GUI thread.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from pyqtgraph.functions import rescaleData

from hardware.base import Frame
from retina_gui.core.imaging.auto_exposure import saturation_dn

LEVELS_LOW_PERCENTILE = 1.0  # auto levels: black at this percentile of the frame
RATE_WINDOW = 20  # frames over which the camera's frame rate is measured


class FrameMailbox:
    """Holds only the newest frame (thread-safe) and the arrival times of recent frames."""

    def __init__(self) -> None:
        self._arrived = threading.Condition()
        self._frame: Frame | None = None
        self._fresh = False
        self.received = 0  # frames put so far
        self._arrivals: deque[float] = deque(maxlen=RATE_WINDOW)

    def put(self, frame: Frame) -> None:
        with self._arrived:
            self._frame, self._fresh = frame, True
            self.received += 1
            self._arrivals.append(time.monotonic())
            self._arrived.notify_all()

    def take(self, timeout_s: float = 0.0) -> Frame | None:
        """The newest frame if it was not taken yet (waiting up to `timeout_s` for one), else
        None."""
        with self._arrived:
            if not self._fresh and timeout_s > 0:
                self._arrived.wait(timeout_s)
            if not self._fresh:
                return None
            self._fresh = False
            return self._frame

    def rate_hz(self) -> float:
        with self._arrived:
            if len(self._arrivals) < 2:
                return 0.0
            span = self._arrivals[-1] - self._arrivals[0]
            return (len(self._arrivals) - 1) / span if span > 0 else 0.0


@dataclass
class LiveImage:
    """One frame ready for display: `image[row, col]` is the maximum of the frame's block
    [row * factor : (row + 1) * factor, col * factor : ...], `saturated` 1 where that block holds
    a saturated pixel (`clipped`: any does), `levels` black and white for the frame, `shown` the
    8-bit image painted, `image` at `shown_levels` (the frame's levels or those locked)."""

    frame: Frame
    factor: int
    image: np.ndarray
    saturated: np.ndarray
    clipped: bool
    levels: tuple[float, float]
    shown: np.ndarray
    shown_levels: tuple[float, float]


def block_shape(shape: tuple[int, int], factor: int) -> tuple[int, int]:
    """The display image's shape: edge blocks cut by the frame's border count whole."""
    return -(-shape[0] // factor), -(-shape[1] // factor)


def block_max(data: np.ndarray, factor: int, out: np.ndarray) -> np.ndarray:
    """Maxima of `data` over factor x factor blocks, written into `out` (of `block_shape`):
    over each block's rows first (whole rows at a time), then over its columns."""
    rows = data[::factor]  # the maximum over each block's rows, at full width
    for dy in range(1, factor):
        part, first = data[dy::factor], rows
        if dy == 1:  # a new array: the first maximum written into it (and a cut edge copied)
            rows = np.empty_like(first)
            rows[len(part) :] = first[len(part) :]
        np.maximum(first[: len(part)], part, out=rows[: len(part)])
    np.copyto(out, rows[:, ::factor])
    for dx in range(1, factor):
        part = rows[:, dx::factor]
        corner = out[:, : part.shape[1]]
        np.maximum(corner, part, out=corner)
    return out


def display_levels(data: np.ndarray, peak: float, bit_depth: int) -> tuple[float, float]:
    """Black at the frame's background (its 1st percentile, on every 4th pixel: fast), white at
    its brightest pixel `peak`, so a dim spot is a spot and a bright one is not a blob."""
    low = float(np.percentile(data[::4, ::4], LEVELS_LOW_PERCENTILE))
    return low, max(float(peak), low + min(16.0, float((1 << bit_depth) - 1) - low))


def eight_bit(image: np.ndarray, levels: tuple[float, float]) -> np.ndarray:
    """`image` as pyqtgraph's ImageItem paints a grey image at these levels (its own scaling,
    the same bytes): black at levels[0], white at levels[1]. An 8- or 16-bit image goes through
    a table of that scaling of each value up to its brightest (one look-up, not pyqtgraph's
    pass of a few dozen chunks)."""
    low, high = levels
    scale = 255.0 / ((high - low) or 1)
    if image.dtype.kind == "u" and image.dtype.itemsize <= 2:
        values = np.arange(int(image.max()) + 1, dtype=image.dtype)
        return np.take(rescaleData(values, scale, low, dtype=np.ubyte), image)
    return rescaleData(image, scale, low, dtype=np.ubyte)


def prepare(
    frame: Frame,
    factor: int,
    into: LiveImage | None = None,
    levels: tuple[float, float] | None = None,
) -> LiveImage:
    """`frame` ready for display at `factor`, written into the buffers of `into` (an earlier
    LiveImage no one shows any more) where they fit, its 8-bit image at `levels` (locked ones;
    by default the frame's own)."""
    data = frame.data
    shape = block_shape(data.shape, factor)
    fits = into is not None and into.saturated.shape == shape
    if factor == 1:
        image = data  # the frame itself: nothing to copy
    else:
        own = fits and into.factor == factor and into.image.dtype == data.dtype
        image = block_max(data, factor, into.image if own else np.empty(shape, data.dtype))
    saturated = into.saturated if fits else np.empty(shape, np.uint8)
    peak = image.max()
    clip_dn = saturation_dn(frame.bit_depth)
    np.greater_equal(image, clip_dn, out=saturated.view(bool))
    own = display_levels(data, peak, frame.bit_depth)
    shown_levels = own if levels is None else levels
    shown = eight_bit(image, shown_levels)
    clipped = bool(peak >= clip_dn)
    return LiveImage(frame, factor, image, saturated, clipped, own, shown, shown_levels)


class DisplayPipeline:
    """A thread preparing the mailbox's newest frame for display at `factor`, and the hand-over
    of the newest prepared one to the GUI thread (`take`) through three reused buffers."""

    def __init__(self, mailbox: FrameMailbox, factor: int = 1) -> None:
        self.mailbox = mailbox
        self.factor = factor  # set by the GUI thread as the view zooms
        self.levels: tuple[float, float] | None = None  # locked levels (GUI thread), or None
        self.prepared = 0
        self._buffers: list[LiveImage | None] = [None, None, None]
        self._writing, self._ready, self._shown = 0, None, None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="live-display", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            frame = self.mailbox.take(timeout_s=0.1)
            if frame is not None:
                self.publish(frame)

    def publish(self, frame: Frame) -> None:
        """Prepare `frame` into the free buffer and make it the newest ready one (a ready one
        not taken yet is dropped: its buffer is written next)."""
        slot = self._writing
        self._buffers[slot] = prepare(frame, self.factor, self._buffers[slot], self.levels)
        with self._lock:
            self._ready = slot
            self._writing = next(i for i in range(3) if i not in (self._ready, self._shown))
            self.prepared += 1

    def take(self) -> LiveImage | None:
        """The newest prepared frame if not taken yet, else None; it stays untouched until the
        next `take` returns another."""
        with self._lock:
            if self._ready is None:
                return None
            self._shown, self._ready = self._ready, None
            return self._buffers[self._shown]
