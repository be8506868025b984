"""A conformance suite every driver passes: simulated devices directly, real ones over fakes."""

import threading
from pathlib import Path

import numpy as np
import pytest

from hardware.base import (
    Camera,
    DeviceLostError,
    Display,
    Frame,
    FrameFormatError,
    HardwareError,
    Radiometer,
    RadiometerReading,
    SettingError,
    SoftLimitError,
    Stage,
    TemperatureProbe,
)
from hardware.drivers.apt_stage import AptStage
from hardware.drivers.manual_stage import ManualStage
from hardware.drivers.opencv_camera import OpenCVCamera
from hardware.drivers.pm100 import PM100
from hardware.drivers.serial_probe import SerialProbe
from hardware.drivers.usbtmc import UsbTmcLink
from hardware.presets import load_camera_preset
from hardware.profile import load_bench

from .fakes import FakeAptController, FakeCapture, FakePM100, FakeSerialLine

Z8_COUNTS_PER_MM = 34554.96
VIKY_PRESET = Path(__file__).parent / "data" / "viky-400.toml"


# -- stages -------------------------------------------------------------------------------------
def make_stage(kind):
    if kind == "sim":
        return load_bench("sim", seed=0).stages["relay"], None
    if kind == "apt":
        fake = FakeAptController(position_counts=round(10.0 * Z8_COUNTS_PER_MM))
        return AptStage(fake, "relay", (0.0, 25.0), Z8_COUNTS_PER_MM, poll_interval_s=0.0), fake
    asked = []

    def operator(name, target_mm):  # reads the vernier to 0.01 mm and confirms
        asked.append((name, target_mm))
        return round(target_mm, 2)

    return ManualStage("screen", (80.0, 130.0), 100.0, 80.0, operator), asked


STAGES = ["sim", "apt", "manual"]


@pytest.mark.parametrize("kind", STAGES)
def test_stage_protocol_and_metadata(kind):
    stage, _ = make_stage(kind)
    assert isinstance(stage, Stage)
    assert stage.kind == ("manual" if kind == "manual" else "motorised")
    low, high = stage.limits_mm
    assert low < stage.position_mm < high
    assert not stage.is_moving


@pytest.mark.parametrize("kind", STAGES)
def test_stage_moves_to_target_and_by_delta(kind):
    stage, _ = make_stage(kind)
    low, high = stage.limits_mm
    target = low + 0.6 * (high - low) + 0.1234
    stage.move_to(target)
    stage.wait(30.0)
    assert stage.position_mm == pytest.approx(target, abs=0.006)
    stage.move_by(-1.5)
    stage.wait(30.0)
    assert stage.position_mm == pytest.approx(target - 1.5, abs=0.006)
    assert not stage.is_moving


@pytest.mark.parametrize("kind", STAGES)
def test_stage_soft_limits_refuse_before_moving(kind):
    stage, log = make_stage(kind)
    before = stage.position_mm
    sent = len(log.written) if kind == "apt" else len(log or [])
    low, high = stage.limits_mm
    for bad in (high + 0.001, low - 5.0, float("nan")):
        with pytest.raises(SoftLimitError, match="soft limits"):
            stage.move_to(bad)
    with pytest.raises(SoftLimitError):
        stage.move_by(high - low)
    assert stage.position_mm == pytest.approx(before)
    assert not stage.is_moving
    if kind == "apt":  # only status requests went out: no move message
        assert all(m[:2] == bytes([0x90, 0x04]) for m in log.written[sent:])
    if kind == "manual":
        assert len(log) == sent == 0  # the operator was never asked


@pytest.mark.parametrize("kind", STAGES)
def test_stage_home_and_stop(kind):
    stage, _ = make_stage(kind)
    stage.home()
    stage.wait(30.0)
    assert stage.position_mm == pytest.approx(stage.limits_mm[0], abs=0.006)
    low, high = stage.limits_mm
    stage.move_to(high - 1.0)
    stage.stop()
    stage.wait(30.0)
    assert not stage.is_moving
    assert low - 1e-9 <= stage.position_mm <= high - 1.0 + 1e-9


def test_manual_stage_asks_the_operator_and_honours_cancel():
    stage, asked = make_stage("manual")
    stage.move_to(101.2345)
    assert asked == [("screen", 101.2345)]
    assert stage.position_mm == 101.23  # the confirmed reading, not the request
    cancelling = ManualStage("screen", (80.0, 130.0), 100.0, 80.0, lambda name, mm: None)
    with pytest.raises(HardwareError, match="cancelled"):
        cancelling.move_to(110.0)
    assert cancelling.position_mm == 100.0
    with pytest.raises(HardwareError, match="operator"):
        ManualStage("screen", (80.0, 130.0), 100.0, 80.0, None).move_to(110.0)


# -- cameras ------------------------------------------------------------------------------------
def make_camera(kind, tmp_path):
    if kind == "sim":
        return load_bench("sim", seed=0).camera, None
    if kind == "opencv":
        preset = load_camera_preset("cam-25mm")
        capture = FakeCapture(preset.width, preset.height, raw16=True)
        return OpenCVCamera(capture, "uvc", preset, exposure_unit_us=100.0), capture
    import genicam

    from hardware.drivers.genicam_camera import open_genicam_camera

    cti = str(Path(genicam.__file__).parent / "viky.cti")
    camera = open_genicam_camera(cti, "viky", load_camera_preset(str(VIKY_PRESET)), "0")
    return camera, None


CAMERAS = ["sim", "opencv", "genicam"]


@pytest.fixture(params=CAMERAS)
def camera(request, tmp_path):
    if request.param == "genicam":
        for module in ("harvesters", "genicam"):
            pytest.importorskip(module, reason="the optional genicam extra is not installed")
    cam, handle = make_camera(request.param, tmp_path)
    cam.kind_under_test, cam.fake = request.param, handle
    yield cam
    cam.close()


def test_camera_protocol_and_metadata(camera):
    assert isinstance(camera, Camera)
    assert camera.intrinsics.width == camera.width
    assert camera.intrinsics.height == camera.height
    assert camera.intrinsics.camera_matrix.shape == (3, 3)
    assert camera.exposure_range_us[0] < camera.exposure_range_us[1]
    assert camera.gain_range_db[0] < camera.gain_range_db[1]


def test_camera_refuses_settings_out_of_range(camera):
    exposure, gain = camera.exposure_us, camera.gain_db
    for bad in (camera.exposure_range_us[1] * 2, -1.0, float("nan")):
        with pytest.raises(SettingError, match="exposure"):
            camera.set_exposure(bad)
    with pytest.raises(SettingError, match="gain"):
        camera.set_gain(camera.gain_range_db[1] + 1)
    assert (camera.exposure_us, camera.gain_db) == (exposure, gain)


def test_camera_settings_in_range(camera):
    if camera.kind_under_test == "genicam":  # the simulated producer has no exposure or gain
        with pytest.raises(SettingError, match="no ExposureTime"):
            camera.set_exposure(1000.0)
        return
    camera.set_exposure(2500.0)
    camera.set_gain(6.0)
    assert (camera.exposure_us, camera.gain_db) == (2500.0, 6.0)
    frame = camera.grab()
    assert (frame.exposure_us, frame.gain_db) == (2500.0, 6.0)


def test_camera_grab_gives_whole_frames(camera):
    first, second = camera.grab(), camera.grab()
    for frame in (first, second):
        assert isinstance(frame, Frame)
        assert frame.data.shape == (camera.height, camera.width)
        assert frame.data.dtype == (np.uint16 if camera.bit_depth > 8 else np.uint8)
        assert frame.bit_depth == camera.bit_depth
        assert int(frame.data.max()) < 1 << camera.bit_depth
    assert second.frame_id > first.frame_id
    assert second.timestamp >= first.timestamp


def test_camera_streams_on_a_background_thread(camera):
    frames, threads, three = [], set(), threading.Event()

    def on_frame(frame):
        frames.append(frame)
        threads.add(threading.current_thread().name)
        if len(frames) >= 3:
            three.set()

    camera.start_stream(on_frame)
    assert camera.is_streaming
    with pytest.raises(HardwareError, match="already streaming"):
        camera.start_stream(on_frame)
    assert three.wait(20.0)
    camera.stop_stream()
    assert not camera.is_streaming
    assert threading.current_thread().name not in threads
    ids = [f.frame_id for f in frames]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)


@pytest.mark.parametrize("kind", ["sim", "opencv"])
def test_camera_loss_raises_and_recovers(kind, tmp_path):
    camera, fake = make_camera(kind, tmp_path)
    unplug = camera.disconnect if kind == "sim" else lambda: setattr(fake, "unplugged", True)
    replug = camera.reconnect if kind == "sim" else lambda: setattr(fake, "unplugged", False)
    camera.grab()
    unplug()
    with pytest.raises(DeviceLostError, match="reconnect"):
        camera.grab()
    camera.start_stream(lambda frame: None)  # a stream ends on loss and says why
    camera._stream._thread.join(5.0)
    assert not camera.is_streaming
    assert isinstance(camera.stream_error, DeviceLostError)
    replug()
    assert camera.grab().data.shape == (camera.height, camera.width)
    camera.close()


def test_opencv_camera_raw16_and_units():
    preset = load_camera_preset("cam-25mm")
    capture = FakeCapture(preset.width, preset.height, raw16=True)
    camera = OpenCVCamera(capture, "uvc", preset, exposure_unit_us=100.0)
    import cv2

    assert capture.props[cv2.CAP_PROP_CONVERT_RGB] == 0  # raw frames for a 12-bit sensor
    assert capture.props[cv2.CAP_PROP_FOURCC] == cv2.VideoWriter_fourcc(*"Y16 ")
    camera.set_exposure(5000.0)
    assert capture.props[cv2.CAP_PROP_EXPOSURE] == 50.0  # V4L2 counts 100 us steps
    assert camera.grab().data.dtype == np.uint16
    refusing = FakeCapture(preset.width, preset.height)
    refusing.SUPPORTED = refusing.SUPPORTED - {cv2.CAP_PROP_GAIN}
    with pytest.raises(SettingError, match="refused gain"):
        OpenCVCamera(refusing, "uvc", preset).set_gain(3.0)
    with pytest.raises(HardwareError, match="could not open"):
        OpenCVCamera(FakeCapture(8, 8, opened=False), "uvc", preset)


def test_opencv_camera_refuses_wrong_frame_size():
    preset = load_camera_preset("cam-25mm")
    camera = OpenCVCamera(FakeCapture(640, 480), "uvc", preset)
    with pytest.raises(FrameFormatError, match="preset"):
        camera.grab()


# -- displays -----------------------------------------------------------------------------------
@pytest.fixture(params=["sim", "qt"])
def display(request):
    if request.param == "sim":
        device = load_bench("sim", seed=0).display
    else:
        request.getfixturevalue("qapp")
        from PySide6.QtGui import QGuiApplication

        from hardware.drivers.qt_display import QtDisplay

        size = QGuiApplication.primaryScreen().geometry().size()
        device = QtDisplay("oled", 0, size.width(), size.height(), 0.0096, 8, 2.2)
    yield device
    device.close()


def test_display_protocol_and_metadata(display):
    assert isinstance(display, Display)
    assert display.pixel_pitch_mm == 0.0096
    assert display.radiometry.dn_for(1.0) == 255
    assert display.radiometry.radiance(255) == pytest.approx(1.0)


def test_display_refuses_malformed_frames(display):
    counter = display.frame_counter
    for bad in (
        np.zeros((display.height, display.width + 1), np.uint8),
        np.zeros((display.height, display.width), np.uint16),
        np.zeros((display.height, display.width, 3), np.uint8),
        np.zeros((display.height, display.width), np.float32),
    ):
        with pytest.raises(FrameFormatError, match=f"{display.height}, {display.width}"):
            display.show(bad)
    assert display.frame_counter == counter


def test_display_shows_exact_frames(display):
    frame = np.random.default_rng(3).integers(0, 256, (display.height, display.width), np.uint8)
    counter = display.frame_counter
    display.show(frame)
    frame[0, 0] ^= 1  # the display keeps its own copy
    frame[0, 0] ^= 1
    assert np.array_equal(display.current_frame(), frame)
    assert display.frame_counter == counter + 1


# -- probes -------------------------------------------------------------------------------------
@pytest.fixture(params=["sim", "serial"])
def probe(request):
    if request.param == "sim":
        device = load_bench("sim", seed=0).probe
        device.link = None
    else:
        device = SerialProbe(FakeSerialLine([b"23.45\n"]), "probe")
        device.link = device._transport
    yield device
    device.close()


def test_probe_reads_temperatures(probe):
    assert isinstance(probe, TemperatureProbe)
    first, second = probe.read(), probe.read()
    assert 10.0 < first.celsius < 40.0
    assert second.timestamp >= first.timestamp
    if probe.link is not None:
        assert first.celsius == 23.45
        assert probe.link.written == [b"T?\n", b"T?\n"]


def test_serial_probe_errors():
    line = FakeSerialLine([b"ERR\n"])
    with pytest.raises(HardwareError, match="not a temperature"):
        SerialProbe(line, "probe").read()
    line.unplugged = True
    with pytest.raises(DeviceLostError, match="did not answer"):
        SerialProbe(line, "probe").read()


# -- radiometers --------------------------------------------------------------------------------
def make_radiometer(kind):
    """The meter and a function that puts light (W, or a lit screen) on it."""
    if kind == "sim":
        bench = load_bench("sim", seed=0)
        lit = np.zeros((bench.display.height, bench.display.width), np.uint8)
        lit[500:700, 860:1060] = 255

        def light(on):
            bench.display.show(lit if on else np.zeros_like(lit))

        return bench.radiometer, light
    fake = FakePM100()
    link = UsbTmcLink(fake, fake.OUT, fake.IN, "power meter 'pm'", timeout_s=0.1)
    fake.kernel_driver = False

    def light(on):
        fake.power_w = 3e-7 if on else 0.0

    return PM100(link, "pm", aperture_mm=8.9, wavelength_nm=550.0, poll_s=0.0), light


RADIOMETERS = ["sim", "pm100"]


@pytest.mark.parametrize("kind", RADIOMETERS)
def test_radiometer_protocol_zero_and_reading(kind):
    meter, light = make_radiometer(kind)
    assert isinstance(meter, Radiometer) and meter.aperture_mm > 0
    light(False)
    meter.zero()
    dark = meter.read()
    light(True)
    reading = meter.read()
    assert isinstance(reading, RadiometerReading) and reading.wavelength_nm == 550.0
    assert abs(dark.watts) < 1e-9 < reading.watts  # zeroed in the dark, then lit
    assert reading.irradiance_w_m2 == pytest.approx(
        reading.watts / (np.pi * (meter.aperture_mm / 2000) ** 2)
    )
    with pytest.raises(SettingError):
        meter.set_wavelength(50.0)
    assert meter.wavelength_nm == 550.0
    meter.close()
    with pytest.raises(HardwareError, match="closed"):
        meter.read()
