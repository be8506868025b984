"""A GenICam camera (GigE Vision / USB3 Vision) through `harvesters` and a GenTL producer (.cti).

Optional: install the `genicam` extra. ExposureTime (us) and Gain (dB) are standard SFNC features;
when a camera lacks one, setting it raises SettingError. Colour formats are reduced to grey.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path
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

MONO_FORMATS = {"Mono8": 8, "Mono10": 10, "Mono12": 12, "Mono16": 16}
COLOUR_CHANNELS = {"RGB8": 3, "BGR8": 3, "RGBa8": 4, "BGRa8": 4}


class GenICamCamera(CameraBase):
    def __init__(self, harvester: Any, acquirer: Any, name: str, preset: CameraPreset) -> None:
        self._harvester, self._acquirer = harvester, acquirer
        self._nodes = acquirer.remote_device.node_map
        self._init_camera(name, preset, frame_rate_hz=30.0)
        size = (self._nodes.Height.value, self._nodes.Width.value)
        if size != (preset.height, preset.width):
            self._release()
            raise FrameFormatError(
                f"camera '{name}' has a {size[1]}x{size[0]} sensor, the preset '{preset.name}' "
                f"says {preset.width}x{preset.height}; pick the matching camera preset"
            )
        self._format = self._choose_format()
        for feature, attribute in (("ExposureTime", "_exposure_us"), ("Gain", "_gain_db")):
            if self._nodes.has_node(feature):
                setattr(self, attribute, float(self._nodes.get_node(feature).value))
        self._ids = itertools.count(1)
        acquirer.start()

    def _choose_format(self) -> str:
        node = self._nodes.PixelFormat
        wanted = [f for f, bits in MONO_FORMATS.items() if bits == self.bit_depth]
        available = set(getattr(node, "symbolics", ()))
        for pixel_format in wanted:
            if pixel_format in available and pixel_format != node.value:
                node.value = pixel_format
        return node.value

    def _write(self, feature: str, value: float) -> None:
        if not self._nodes.has_node(feature):
            raise SettingError(f"camera '{self.name}' has no {feature} feature")
        node = self._nodes.get_node(feature)
        if not node.min <= value <= node.max:
            raise SettingError(
                f"camera '{self.name}': {feature} {value:g} outside the camera's own range "
                f"[{node.min:g}, {node.max:g}]"
            )
        node.value = value

    def _apply_exposure(self, exposure_us: float) -> None:
        self._write("ExposureTime", exposure_us)

    def _apply_gain(self, gain_db: float) -> None:
        self._write("Gain", gain_db)

    def _to_mono(self, component: Any) -> np.ndarray:
        data = np.asarray(component.data)
        channels = COLOUR_CHANNELS.get(self._format, 1)
        image = data.reshape(component.height, component.width, channels)
        if channels == 1:
            image = image[:, :, 0]
        else:
            code = cv2.COLOR_RGB2GRAY if self._format.startswith("RGB") else cv2.COLOR_BGR2GRAY
            image = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), code)
        return image.astype(np.uint16 if self.bit_depth > 8 else np.uint8)

    def grab(self, timeout_s: float = 5.0) -> Frame:
        exposure, gain = self._exposure_us, self._gain_db
        try:
            with self._lock, self._acquirer.fetch(timeout=timeout_s) as buffer:
                data = self._to_mono(buffer.payload.components[0])
        except (TimeoutError, RuntimeError, OSError) as error:
            raise DeviceLostError(
                f"camera '{self.name}' delivered no frame in {timeout_s:g} s ({error}); check "
                "the link, then reconnect and retry"
            ) from error
        except Exception as error:  # GenTL errors are the producer's own classes
            if type(error).__module__.startswith(("genicam", "harvesters")):
                raise DeviceLostError(f"camera '{self.name}': {error}") from error
            raise
        return Frame(data, time.time(), exposure, gain, next(self._ids), self.bit_depth)

    def _release(self) -> None:
        self._acquirer.destroy()
        self._harvester.reset()

    def close(self) -> None:
        self.stop_stream()
        self._acquirer.stop()
        self._release()


def open_genicam_camera(
    cti_path: str, name: str, preset: CameraPreset, serial_number: str | None = None
) -> GenICamCamera:
    """Open the camera with this serial number (or the first one) through the GenTL producer."""
    try:
        from harvesters.core import Harvester
    except ImportError as error:
        raise DeviceNotFoundError(
            f"camera '{name}': the GenICam driver needs the optional extra: "
            "pip install 'retina-workbench[genicam]'"
        ) from error
    if not Path(cti_path).is_file():
        raise DeviceNotFoundError(
            f"camera '{name}': GenTL producer {cti_path} not found; install the camera vendor's "
            "GenTL producer and give its .cti path as cti in the bench profile"
        )
    harvester = Harvester()
    harvester.add_file(cti_path)
    harvester.update()
    devices = harvester.device_info_list
    wanted = [
        i
        for i, d in enumerate(devices)
        if serial_number is None or d.serial_number == serial_number
    ]
    if not wanted:
        seen = ", ".join(f"{d.model} (serial {d.serial_number})" for d in devices) or "none"
        harvester.reset()
        raise DeviceNotFoundError(
            f"camera '{name}': no GenICam camera with serial number {serial_number} through "
            f"{cti_path} (found: {seen}); connect it or fix serial_number"
        )
    return GenICamCamera(harvester, harvester.create(wanted[0]), name, preset)
