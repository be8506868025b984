"""A UVC camera through OpenCV's VideoCapture, with exposure and gain where the backend has them.

Exposure and gain units are the backend's (V4L2's exposure is in 100 us steps); the profile states
them (exposure_unit_us, gain_unit_db). For 16-bit sensors CAP_PROP_CONVERT_RGB is switched off so
frames arrive raw; colour frames are reduced to grey.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import cv2
import numpy as np

from hardware.base import (
    DeviceLostError,
    DeviceNotFoundError,
    Frame,
    FrameFormatError,
    SettingError,
)
from hardware.camera_base import CameraBase
from hardware.presets import CameraPreset

AUTO_EXPOSURE_MANUAL = 1  # V4L2: 1 manual, 3 aperture priority


class OpenCVCamera(CameraBase):
    def __init__(
        self,
        capture: Any,
        name: str,
        preset: CameraPreset,
        exposure_unit_us: float = 100.0,
        gain_unit_db: float = 1.0,
        frame_rate_hz: float = 30.0,
    ) -> None:
        if not capture.isOpened():
            raise DeviceNotFoundError(
                f"camera '{name}': OpenCV could not open the capture device; check it is plugged "
                "in, not used by another program, and the index in the bench profile"
            )
        self._init_camera(name, preset, frame_rate_hz)
        self._capture = capture
        self._exposure_unit, self._gain_unit = exposure_unit_us, gain_unit_db
        self._ids = itertools.count(1)
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        if self.bit_depth > 8:  # raw 16-bit grey (V4L2 'Y16 '), not converted to 8-bit BGR
            capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"Y16 "))
            capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, AUTO_EXPOSURE_MANUAL)
        self._exposure_us = capture.get(cv2.CAP_PROP_EXPOSURE) * exposure_unit_us
        self._gain_db = capture.get(cv2.CAP_PROP_GAIN) * gain_unit_db

    def _set(self, prop: int, value: float, setting: str) -> None:
        if not self._capture.set(prop, value):
            raise SettingError(
                f"camera '{self.name}': the capture backend refused {setting}={value:g}; this "
                "camera or backend may not support it"
            )

    def _apply_exposure(self, exposure_us: float) -> None:
        self._set(cv2.CAP_PROP_EXPOSURE, exposure_us / self._exposure_unit, "exposure")

    def _apply_gain(self, gain_db: float) -> None:
        self._set(cv2.CAP_PROP_GAIN, gain_db / self._gain_unit, "gain")

    def _to_mono(self, image: np.ndarray) -> np.ndarray:
        if image.ndim == 3 and image.shape[2] == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        elif image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if image.shape != (self.height, self.width):
            raise FrameFormatError(
                f"camera '{self.name}' delivered {image.shape} frames, the preset says "
                f"({self.height}, {self.width}); pick the matching camera preset"
            )
        return image.astype(np.uint16 if self.bit_depth > 8 else np.uint8, copy=False)

    def grab(self, timeout_s: float = 5.0) -> Frame:
        try:
            with self._lock:
                ok, image = self._capture.read()
        except cv2.error as error:
            raise DeviceLostError(f"camera '{self.name}': capture failed ({error})") from error
        if not ok or image is None:
            raise DeviceLostError(
                f"camera '{self.name}' returned no frame (unplugged or stalled); reconnect, retry"
            )
        data = self._to_mono(image)
        frame_id = next(self._ids)
        return Frame(data, time.time(), self._exposure_us, self._gain_db, frame_id, self.bit_depth)

    def close(self) -> None:
        self.stop_stream()
        self._capture.release()


def open_opencv_camera(index: int, name: str, preset: CameraPreset, **options: Any) -> OpenCVCamera:
    """Open capture device `index` (V4L2 on Linux) for the camera described by `preset`."""
    backend = cv2.CAP_V4L2 if hasattr(cv2, "CAP_V4L2") else cv2.CAP_ANY
    return OpenCVCamera(cv2.VideoCapture(index, backend), name, preset, **options)
