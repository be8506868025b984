"""The simulated camera: renders what the simulated display shows, through the twin.

A grab exposes from the moment it is called for the camera's exposure time, integrating the
scenes the panel showed over that window (a proportional mix when a refresh switched them), and
returns once the sensor has been read out: simulated time moves on by the exposure plus the
readout, or by the frame period when that is longer.
"""

from __future__ import annotations

import hashlib
import itertools
from collections import OrderedDict

import numpy as np

from hardware.base import DeviceLostError, Frame, HardwareError
from hardware.camera_base import CameraBase
from hardware.presets import CameraPreset
from hardware.sim.display import Scene, SimDisplay
from hardware.sim.twin import SimTwin

KEPT_SCENES = 4096  # shown images whose grab counts are remembered
DEFAULT_READOUT_MS = 15.0  # a 3-Mpixel 12-bit global-shutter sensor read at about 65 frames/s


class GrabKeys:
    """The key of each grab: a digest of the image shown and how many times it was grabbed before.

    The twin draws a frame's noise and jitter from this key, so the k-th grab of a scene is the same
    in a run resumed after a crash as in one that never stopped, and repeated grabs of one scene
    stay independent.
    """

    def __init__(self) -> None:
        self._shown: tuple[int, tuple[int, ...]] | None = None  # display frame counter, digest
        self._grabs: OrderedDict[tuple[int, ...], int] = OrderedDict()

    def next(self, scene: Scene) -> tuple[int, ...]:
        counter = scene.counter
        if self._shown is None or self._shown[0] != counter:
            digest = hashlib.blake2b(scene.frame.data, digest_size=16).digest()
            self._shown = (counter, tuple(int(w) for w in np.frombuffer(digest, np.uint32)))
        digest = self._shown[1]
        count = self._grabs.pop(digest, 0)
        self._grabs[digest] = count + 1
        if len(self._grabs) > KEPT_SCENES:
            self._grabs.popitem(last=False)
        return (*digest, count)


class SimCamera(CameraBase):
    """Camera of the twin. `intrinsics` is the preset (the calibrated camera the paper assumes)."""

    def __init__(
        self,
        name: str,
        preset: CameraPreset,
        display: SimDisplay,
        twin: SimTwin,
        exposure_us: float,
        gain_db: float,
        frame_rate_hz: float,
        readout_ms: float = DEFAULT_READOUT_MS,
    ) -> None:
        self._init_camera(name, preset, frame_rate_hz)
        self.readout_s = readout_ms * 1e-3
        self.set_exposure(exposure_us)
        self.set_gain(gain_db)
        self._display, self._twin = display, twin
        self._ids = itertools.count(1)
        self._keys = GrabKeys()
        self._connected, self._closed = True, False
        # the display frame counters the last grab saw and each one's share of its exposure
        self.last_exposed: tuple[tuple[int, float], ...] = ()

    def grab(self, timeout_s: float = 5.0) -> Frame:
        with self._lock:
            if self._closed:
                raise HardwareError(f"camera '{self.name}' is closed; open the bench again")
            if not self._connected:
                raise DeviceLostError(
                    f"camera '{self.name}' is not responding (disconnected); reconnect it and retry"
                )
            exposure, gain = self._exposure_us, self._gain_db
            clock, display = self._twin.clock, self._display
            timestamp = clock.now()
            seen = display.exposed(timestamp, timestamp + exposure * 1e-6)
            key = self._keys.next(seen[-1][0])  # a mixed frame counts as a grab of the newest
            scenes = [(scene.frame, share) for scene, share in seen]
            data = self._twin.render(
                scenes, display.bit_depth, exposure, gain, key, display.brightness
            )
            self.last_exposed = tuple((scene.counter, share) for scene, share in seen)
            # the exposure and the readout, or one frame period when that is longer
            clock.advance(max(exposure * 1e-6 + self.readout_s, 1.0 / self.frame_rate_hz))
            return Frame(data, timestamp, exposure, gain, next(self._ids), self.bit_depth)

    def disconnect(self) -> None:
        """Simulate unplugging the camera: grabs raise DeviceLostError until reconnect()."""
        self._connected = False

    def reconnect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self.stop_stream()
        self._closed = True
