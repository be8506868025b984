"""What every camera driver shares: preset attributes, checked exposure and gain, streaming."""

from __future__ import annotations

import threading
from collections.abc import Callable

from hardware.base import Frame, HardwareError
from hardware.checks import check_setting
from hardware.presets import CameraPreset
from hardware.streaming import FrameStream


class CameraBase:
    """Drivers subclass this, implement grab(), and the hooks that write a setting to the device."""

    def _init_camera(self, name: str, preset: CameraPreset, frame_rate_hz: float) -> None:
        self.name, self.preset = name, preset
        self.width, self.height = preset.width, preset.height
        self.pixel_pitch_mm, self.bit_depth = preset.pixel_pitch_mm, preset.bit_depth
        self.exposure_range_us, self.gain_range_db = preset.exposure_range_us, preset.gain_range_db
        self.intrinsics = preset.intrinsics  # the calibrated camera
        self.frame_rate_hz = frame_rate_hz
        self._exposure_us, self._gain_db = preset.exposure_range_us[0], preset.gain_range_db[0]
        self._stream: FrameStream | None = None
        self._lock = threading.Lock()  # one acquisition at a time (stream thread and callers)

    def _apply_exposure(self, exposure_us: float) -> None:
        """Write the exposure to the device (nothing to write for the simulated camera)."""

    def _apply_gain(self, gain_db: float) -> None:
        """Write the gain to the device."""

    @property
    def exposure_us(self) -> float:
        return self._exposure_us

    def set_exposure(self, exposure_us: float) -> None:
        value = check_setting(self.name, "exposure_us", exposure_us, self.exposure_range_us)
        self._apply_exposure(value)
        self._exposure_us = value

    @property
    def gain_db(self) -> float:
        return self._gain_db

    def set_gain(self, gain_db: float) -> None:
        value = check_setting(self.name, "gain_db", gain_db, self.gain_range_db)
        self._apply_gain(value)
        self._gain_db = value

    def grab(self, timeout_s: float = 5.0) -> Frame:
        raise NotImplementedError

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
        """Why the last stream ended by itself (e.g. DeviceLostError); None while it runs."""
        return None if self._stream is None else self._stream.error
