"""The simulated camera: renders what the simulated display shows, through the twin."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable

from hardware.base import DeviceLostError, Frame, HardwareError
from hardware.checks import check_setting
from hardware.presets import CameraPreset
from hardware.sim.display import SimDisplay
from hardware.sim.twin import SimTwin
from hardware.streaming import FrameStream


class SimCamera:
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
    ) -> None:
        self.name, self.preset = name, preset
        self.width, self.height = preset.width, preset.height
        self.pixel_pitch_mm, self.bit_depth = preset.pixel_pitch_mm, preset.bit_depth
        self.exposure_range_us, self.gain_range_db = preset.exposure_range_us, preset.gain_range_db
        self.intrinsics = preset.intrinsics
        self.frame_rate_hz = frame_rate_hz
        self._display, self._twin = display, twin
        self._exposure_us = check_setting(name, "exposure_us", exposure_us, self.exposure_range_us)
        self._gain_db = check_setting(name, "gain_db", gain_db, self.gain_range_db)
        self._ids = itertools.count(1)
        self._stream: FrameStream | None = None
        self._connected, self._closed = True, False
        self._lock = threading.Lock()

    @property
    def exposure_us(self) -> float:
        return self._exposure_us

    def set_exposure(self, exposure_us: float) -> None:
        self._exposure_us = check_setting(
            self.name, "exposure_us", exposure_us, self.exposure_range_us
        )

    @property
    def gain_db(self) -> float:
        return self._gain_db

    def set_gain(self, gain_db: float) -> None:
        self._gain_db = check_setting(self.name, "gain_db", gain_db, self.gain_range_db)

    def grab(self, timeout_s: float = 5.0) -> Frame:
        with self._lock:
            if self._closed:
                raise HardwareError(f"camera '{self.name}' is closed; open the bench again")
            if not self._connected:
                raise DeviceLostError(
                    f"camera '{self.name}' is not responding (disconnected); reconnect it and retry"
                )
            exposure, gain = self._exposure_us, self._gain_db
            clock = self._twin.clock
            # the exposure happens now; simulated time moves on by one frame period
            data = self._twin.render(
                self._display.current_frame(), self._display.bit_depth, exposure, gain
            )
            timestamp = clock.now()
            clock.advance(max(exposure * 1e-6, 1.0 / self.frame_rate_hz))
            return Frame(data, timestamp, exposure, gain, next(self._ids), self.bit_depth)

    def start_stream(self, on_frame: Callable[[Frame], None]) -> None:
        if self.is_streaming:
            raise HardwareError(f"camera '{self.name}' is already streaming; stop_stream() first")
        self._stream = FrameStream(self.grab, on_frame, 1.0 / self.frame_rate_hz)

    def stop_stream(self) -> None:
        if self._stream is not None:
            self._stream.stop()
            self._stream = None

    @property
    def is_streaming(self) -> bool:
        return self._stream is not None and self._stream.running

    @property
    def stream_error(self) -> HardwareError | None:
        """Why the last stream ended on its own (None while it runs or after stop_stream)."""
        return None if self._stream is None else self._stream.error

    def disconnect(self) -> None:
        """Simulate unplugging the camera: grabs raise DeviceLostError until reconnect()."""
        self._connected = False

    def reconnect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self.stop_stream()
        self._closed = True
