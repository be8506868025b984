"""The simulated OLED microdisplay: keeps the shown frames, each visible from the refresh after its
show() (plus the panel's latency), for the twin's camera to integrate over its exposure."""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.display_base import DisplayBase
from hardware.sim.clock import SimClock

DEFAULT_REFRESH_HZ = 60.0
# from the refresh that takes a frame to light: the video link, the panel's driver and its scan
# to mid-screen (an OLED pixel itself switches in microseconds)
DEFAULT_LATENCY_MS = 10.0


@dataclass(frozen=True)
class Scene:
    """A shown frame and the simulated time it lights the panel from."""

    visible_s: float
    counter: int  # the display's frame_counter once it was shown
    frame: np.ndarray


class SimDisplay(DisplayBase):
    """A 1920 x 1200 OLED panel (by default) with no backlight leakage; frames are DN images.
    Its luminance control scales every pixel's radiance (the twin reads `brightness`).

    A frame shown at time t lights the panel at the first refresh tick after t (ticks at whole
    multiples of 1/refresh_hz on the simulated clock) plus latency_s; of several frames shown
    between two ticks only the last is ever seen. The whole panel switches at once (a real one
    scans from top to bottom: the twin's switch is its mid-screen row's).
    """

    brightness_control = True

    def __init__(
        self,
        clock: SimClock,
        refresh_hz: float = DEFAULT_REFRESH_HZ,
        latency_ms: float = DEFAULT_LATENCY_MS,
        **settings: Any,
    ) -> None:
        super().__init__(**settings)
        self.clock, self.refresh_hz, self.latency_s = clock, refresh_hz, latency_ms * 1e-3
        self._scenes: deque[Scene] = deque([Scene(-math.inf, 0, self._frame)])
        self._scenes_lock = threading.Lock()

    def visible_from(self, shown_s: float) -> float:
        """When a frame shown at simulated time shown_s lights the panel."""
        period = 1.0 / self.refresh_hz
        return (math.floor(shown_s / period) + 1) * period + self.latency_s

    def show(self, frame: np.ndarray) -> None:
        super().show(frame)
        now = self.clock.now()
        scene = Scene(self.visible_from(now), self.frame_counter, self._frame)
        with self._scenes_lock:
            self._forget_before(now)
            if self._scenes[-1].visible_s >= scene.visible_s:  # replaced before it lit
                self._scenes.pop()
            self._scenes.append(scene)

    def _forget_before(self, when_s: float) -> None:
        """Drop the scenes replaced on the panel before when_s (no exposure can start earlier)."""
        while len(self._scenes) > 1 and self._scenes[1].visible_s <= when_s:
            self._scenes.popleft()

    def exposed(self, start_s: float, end_s: float) -> list[tuple[Scene, float]]:
        """The scenes on the panel during [start_s, end_s], each with its share of that time
        (the shares sum to 1); the camera calls it with its exposure window."""
        with self._scenes_lock:
            self._forget_before(start_s)
            scenes = list(self._scenes)
        ends = [scene.visible_s for scene in scenes[1:]] + [math.inf]
        span = end_s - start_s
        seen = []
        for scene, until in zip(scenes, ends, strict=True):
            overlap = min(until, end_s) - max(scene.visible_s, start_s)
            if overlap > 0:
                seen.append((scene, overlap / span))
        return seen or [(scenes[0], 1.0)]  # an empty window sees what is lit at its start
