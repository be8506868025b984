"""The GenICam driver over a fake acquirer: pixel format, SFNC features, sizes and lost frames."""

import contextlib
from types import SimpleNamespace

import numpy as np
import pytest

from hardware.base import DeviceLostError, FrameFormatError, SettingError
from hardware.drivers.genicam_camera import GenICamCamera
from hardware.presets import load_camera_preset


class Node(SimpleNamespace):
    pass


class FakeNodeMap:
    def __init__(self, width, height):
        self.Width, self.Height = Node(value=width), Node(value=height)
        self.PixelFormat = Node(value="Mono8", symbolics=("Mono8", "Mono12", "Mono16"))
        self._features = {
            "ExposureTime": Node(value=5000.0, min=10.0, max=1e6),
            "Gain": Node(value=0.0, min=0.0, max=18.0),
        }

    def has_node(self, name):
        return name in self._features

    def get_node(self, name):
        return self._features[name]


class FakeAcquirer:
    def __init__(self, width, height):
        self.remote_device = SimpleNamespace(node_map=FakeNodeMap(width, height))
        self.started = self.destroyed = False
        self.lost = False

    def start(self):
        self.started = True

    def stop(self):
        self.started = False

    def destroy(self):
        self.destroyed = True

    @contextlib.contextmanager
    def fetch(self, timeout):
        if self.lost:
            raise TimeoutError("no buffer")
        nodes = self.remote_device.node_map
        data = np.full(nodes.Width.value * nodes.Height.value, 1234, np.uint16)
        component = SimpleNamespace(data=data, width=nodes.Width.value, height=nodes.Height.value)
        yield SimpleNamespace(payload=SimpleNamespace(components=[component]))


def new_camera():
    preset = load_camera_preset("cam-25mm")
    acquirer = FakeAcquirer(preset.width, preset.height)
    harvester = SimpleNamespace(reset=lambda: None)
    return GenICamCamera(harvester, acquirer, "gige", preset), acquirer


def test_mono12_chosen_and_features_read_and_written():
    camera, acquirer = new_camera()
    nodes = acquirer.remote_device.node_map
    assert nodes.PixelFormat.value == "Mono12" and acquirer.started
    assert camera.exposure_us == 5000.0
    camera.set_exposure(2000.0)
    assert nodes.get_node("ExposureTime").value == 2000.0
    with pytest.raises(SettingError, match="camera's own range"):
        camera.set_gain(20.0)  # inside the preset's range, outside the camera's
    frame = camera.grab()
    assert frame.data.shape == (1536, 2048) and frame.data.dtype == np.uint16
    assert frame.data[0, 0] == 1234 and frame.exposure_us == 2000.0


def test_lost_buffers_are_device_lost_and_wrong_sensor_is_refused():
    camera, acquirer = new_camera()
    acquirer.lost = True
    with pytest.raises(DeviceLostError, match="reconnect"):
        camera.grab()
    preset = load_camera_preset("cam-25mm")
    small = FakeAcquirer(640, 480)
    with pytest.raises(FrameFormatError, match="640x480"):
        GenICamCamera(SimpleNamespace(reset=lambda: None), small, "gige", preset)
    assert small.destroyed
