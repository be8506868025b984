"""Display-to-camera latency: how long after a display's show() a grab holds only the new frame.

The blink test: two markers (bright squares left and right of the screen centre) are shown in
turn; after each show() the camera grabs back to back until a frame holds the new marker at its
full level and no trace of the old one ("pure"). The delay from show() to the start of that grab,
over trials whose show() falls at a different moment of the camera's frame each time, bounds the
wait a show-then-grab needs: Bench.settle_time uses it when the profile's [display] settle_ms is
"auto". Levels are judged from reference frames grabbed long after each marker was shown.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from hardware.base import Bench, HardwareError, OperationCancelledError

DEFAULT_TRIALS = 40
AUTO_TRIALS = 16  # the measurement Bench.settle_time makes once per bench when none is given
MARKER_SIDE = 1 / 100  # of the screen height (few lit pixels: cheap on the twin)
MARKER_LEVELS = (1.0, 0.5, 0.25, 0.125)  # of full DN, tried in turn until one does not saturate
REFERENCE_WAIT_S = 0.5  # before the reference frames: far longer than any display's latency
MAX_WAIT_S = 2.0  # a trial with no pure frame this long after show() fails ...
MAX_WAIT_FRAMES = 8  # ... or after this many grab periods, when that is longer
DETECT_SIGMA = 6.0  # a marker pixel is brighter with its marker shown by this many noise sigma
PURE_SIGMA = 6.0  # a pure frame's marker levels lie within this many sigma of the references
MIN_TOLERANCE = 0.005  # ... and within this share of the marker's signal, at least
MIN_MARKER_PX = 9  # camera pixels each marker must light

Progress = Callable[[int, int], None]  # (trials done, trials)


@dataclass(frozen=True)
class LatencyReport:
    """The blink test's trials, each from its show() to the first grab holding only the new
    marker."""

    latency_s: np.ndarray  # per trial: show() -> start of the first pure grab
    frames: np.ndarray  # per trial: grabs from show() to the first pure one, that one included
    shown_s: np.ndarray  # per trial: the bench clock's time at show()
    frame_period_s: float  # the camera's grab period, measured (median)
    mixed_frames: int  # grabs that held some of both markers
    tolerance: float  # a pure frame's largest trace of the old marker (share of its signal)
    marker_level: float  # the markers' DN, of full scale
    # per trial: show() -> the display driver drawing the frame (a driver recording it, such as
    # the Qt window's last_swap_time), else None
    swap_s: np.ndarray | None = None

    @property
    def settle_s(self) -> float:
        """The recommended settle time: the longest delay after which a trial's grab was pure,
        up to the next millisecond (each trial's delay is at or above its true latency)."""
        return math.ceil(float(self.latency_s.max()) * 1e3 - 1e-6) * 1e-3

    def as_dict(self) -> dict:
        def spread(values: np.ndarray, scale: float) -> dict:
            p50, p99 = np.percentile(values, [50, 99]) * scale
            return {"p50": float(p50), "p99": float(p99), "max": float(values.max() * scale)}

        summary = {
            "trials": len(self.latency_s),
            "latency_ms": spread(self.latency_s, 1e3),
            "latency_frames": spread(self.frames, 1.0),
            "frame_period_ms": self.frame_period_s * 1e3,
            "mixed_frames": self.mixed_frames,
            "settle_ms": round(self.settle_s * 1e3, 3),
        }
        if self.swap_s is not None:
            summary["display_swap_ms"] = spread(self.swap_s, 1e3)
        return summary


def _markers(width: int, height: int, bit_depth: int, level: float) -> list[np.ndarray]:
    """Two display frames, each a square marker: left of the centre, then right of it."""
    side = max(2, round(height * MARKER_SIDE))
    dn = max(1, round(level * ((1 << bit_depth) - 1)))
    frames = []
    for centre in (width * 3 // 8, width * 5 // 8):
        frame = np.zeros((height, width), np.uint8 if bit_depth <= 8 else np.uint16)
        top, left = (height - side) // 2, centre - side // 2
        frame[top : top + side, left : left + side] = dn
        frames.append(frame)
    return frames


class _Levels:
    """Where each marker lights the camera and how a frame's light there reads: 0 for the other
    marker's reference frames, 1 for its own."""

    def __init__(self, lit: list[list[np.ndarray]], full_scale: int) -> None:
        (a1, a2), (b1, b2) = [[f.astype(np.float32) for f in pair] for pair in lit]
        a, b = (a1 + a2) / 2, (b1 + b2) / 2
        spread = np.abs(b1[::4, ::4] - b2[::4, ::4])  # a sample of the pixels is plenty
        noise = max(1.4826 * float(np.median(spread)) / math.sqrt(2), 1e-3)
        seen = [a - b > DETECT_SIGMA * noise, b - a > DETECT_SIGMA * noise]
        counts = [int(s.sum()) for s in seen]
        if min(counts) < MIN_MARKER_PX:
            raise HardwareError(
                f"the camera sees nothing of the latency markers ({counts[0]} and {counts[1]} "
                f"pixels brighter than the noise, {MIN_MARKER_PX} needed): check that it looks at "
                "the display's centre through the optics, the focus, and raise the exposure"
            )
        self.saturated = any(
            max(f[s].max() for f in frames) >= full_scale
            for frames, s in zip(([a1, a2], [b1, b2]), seen, strict=True)
        )
        kernel = np.ones((5, 5), np.uint8)
        grown = [cv2.dilate(s.astype(np.uint8), kernel, iterations=2).astype(bool) for s in seen]
        overlap = grown[0] & grown[1]
        self.index = [np.flatnonzero(g & ~overlap) for g in grown]

        def total(image: np.ndarray, marker: int) -> float:
            return float(image.ravel()[self.index[marker]].sum(dtype=np.float64))

        on, off = np.array([total(a, 0), total(b, 1)]), np.array([total(b, 0), total(a, 1)])
        self.off, self.signal = off, on - off

        # the frame-to-frame noise of each marker's sum, lit and dark (two frames of each)
        def sigma(index: np.ndarray) -> float:
            return math.sqrt(
                max(np.square(x1.ravel()[index] - x2.ravel()[index]).sum() / 2 for x1, x2 in pairs)
            )

        pairs = ((a1, a2), (b1, b2))
        relative = [sigma(i) / signal for i, signal in zip(self.index, self.signal, strict=True)]
        self.tolerance = max(PURE_SIGMA * max(relative), MIN_TOLERANCE)

    def read(self, data: np.ndarray) -> np.ndarray:
        """Each marker's level in a frame (0: off, 1: as lit as its reference)."""
        flat = data.ravel()
        sums = np.array([flat[i].sum(dtype=np.float64) for i in self.index])
        return (sums - self.off) / self.signal


def _check_cancel(cancel: threading.Event | None, done: int, trials: int) -> None:
    if cancel is not None and cancel.is_set():
        raise OperationCancelledError(
            f"latency measurement cancelled after {done} of {trials} trials"
        )


def _reference(bench: Bench, cancel: threading.Event | None) -> tuple[list, _Levels, float, float]:
    """Markers whose reference frames do not saturate, their levels, the grab period, the level."""
    display, camera = bench.display, bench.camera
    full_scale = (1 << camera.bit_depth) - 1
    for level in MARKER_LEVELS:
        markers = _markers(display.width, display.height, display.bit_depth, level)
        lit, periods = [], []
        for marker in markers:
            display.show(marker)
            bench.wait(REFERENCE_WAIT_S, cancel)
            first = bench.clock.now()
            pair = [camera.grab().data]
            periods.append(bench.clock.now() - first)
            pair.append(camera.grab().data)
            lit.append(pair)
        levels = _Levels(lit, full_scale)
        if not levels.saturated:
            return markers, levels, float(np.median(periods)), level
    raise HardwareError(
        f"the latency markers saturate the camera even at {MARKER_LEVELS[-1]:g} of full DN; "
        "lower the exposure or the gain"
    )


def _swap_delay(display: object, shown: float) -> float | None:
    """From show() to the driver drawing that frame, when the driver records it."""
    swapped = getattr(display, "last_swap_time", None)
    if swapped is None or getattr(display, "swapped_frame", None) != display.frame_counter:
        return None
    return swapped - shown


def _trial(
    bench: Bench,
    levels: _Levels,
    marker: np.ndarray,
    new: int,
    give_up_s: float,
    check: Callable[[], None],
) -> tuple[float, list[float], int, float | None]:
    """Show the marker `new` and grab until a frame holds only it: the time of show(), the start
    times of the grabs (the last one pure), how many held both markers, and the delay to the
    display driver drawing it (None when the driver does not say)."""
    clock, tol, old = bench.clock, levels.tolerance, 1 - new
    shown = clock.now()
    bench.display.show(marker)
    starts, mixed = [], 0
    while True:
        check()
        starts.append(clock.now())
        if starts[-1] - shown > give_up_s:
            raise HardwareError(
                f"no frame held only the new latency marker within {give_up_s:.3g} s of show(): "
                "the display or the camera is stuck, or the light on the screen changes by "
                "itself (room light, reflections)"
            )
        level = levels.read(bench.camera.grab().data)
        if level[new] >= 1.0 - tol and level[old] <= tol:
            return shown, starts, mixed, _swap_delay(bench.display, shown)
        if not (level[old] >= 1.0 - tol and level[new] <= tol):
            mixed += 1


def measure_latency(
    bench: Bench,
    trials: int = DEFAULT_TRIALS,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    seed: int = 0,
) -> LatencyReport:
    """Blink the markers `trials` times; each show() is delayed by a random part of a frame
    period (from `seed`) so the trials sample every phase of the camera's and display's cycles.
    The display shows its previous frame again at the end. A camera streaming meanwhile (a live
    view) grabs between the trial's grabs: the delays come out longer, never shorter."""
    if trials < 2:
        raise HardwareError(f"the latency measurement needs >= 2 trials, got {trials}")
    display = bench.display
    kept = display.current_frame()
    rng = np.random.default_rng(seed)
    latency, frames, shown, intervals, swaps, mixed = [], [], [], [], [], 0
    try:
        markers, levels, period, level = _reference(bench, cancel)
        give_up_s = max(MAX_WAIT_S, MAX_WAIT_FRAMES * period)
        for trial in range(trials):

            def check(done: int = trial) -> None:
                _check_cancel(cancel, done, trials)

            check()
            new = trial % 2  # the reference frames end with the second marker shown
            bench.wait(rng.uniform(0.0, period), cancel)
            when, starts, held_both, swap = _trial(
                bench, levels, markers[new], new, give_up_s, check
            )
            swaps.append(swap)
            shown.append(when)
            latency.append(starts[-1] - when)
            frames.append(len(starts))
            intervals.extend(np.diff(starts))
            mixed += held_both
            if progress is not None:
                progress(trial + 1, trials)
    finally:
        display.show(kept)
    return LatencyReport(
        np.array(latency),
        np.array(frames),
        np.array(shown),
        float(np.median(intervals)) if intervals else period,
        mixed,
        float(levels.tolerance),
        level,
        None if None in swaps else np.array(swaps),
    )


_MEASURED: dict[str, float] = {}
_MEASURED_LOCK = threading.Lock()


def measured_settle_s(bench: Bench) -> float:
    """The settle time measured on `bench` (AUTO_TRIALS trials), once per process for each bench
    timing: a simulated bench's timing settings and clock mode, else its profile."""
    timing = bench.settings.get("timing")
    if timing:
        key = json.dumps({**timing, "clock": bench.settings.get("clock")}, sort_keys=True)
    else:
        key = bench.profile_path or str(id(bench))
    with _MEASURED_LOCK:
        if key not in _MEASURED:
            _MEASURED[key] = measure_latency(bench, AUTO_TRIALS).settle_s
        return _MEASURED[key]
