"""Device protocols shared by every driver: display, stage, camera, temperature probe,
radiometer, bench.

Callers (the core, the CLI, the GUI) depend on these protocols only, never on a driver class, so
the simulated bench and the real facility are interchangeable. Units: millimetres, microseconds
for exposure, decibels for gain, degrees Celsius, watts and nanometres for radiometry, pixels in
OpenCV's convention.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np


class HardwareError(Exception):
    """Base of every error a device or a bench profile raises; the message says what to do."""


class DeviceNotFoundError(HardwareError):
    """The device named by a profile is not connected or cannot be opened."""


class DeviceLostError(HardwareError):
    """A device disappeared mid-operation; callers may reconnect and retry."""


class SoftLimitError(HardwareError):
    """A stage move would leave the stage's soft limits; nothing moved."""


class FrameFormatError(HardwareError):
    """A frame has the wrong shape or dtype for the device."""


class OperationCancelledError(HardwareError):
    """The operator (or a caller) cancelled a blocking operation."""


class ProfileError(HardwareError):
    """A bench profile is malformed: the message names the file and the key."""


class DeviceTimeoutError(HardwareError):
    """A device did not finish (a move, a frame) within the allowed time."""


class SettingError(HardwareError):
    """A device setting (exposure, gain, ...) is outside its range or not supported."""


@dataclass(frozen=True)
class Frame:
    """One camera frame: pixels indexed [row, col] plus acquisition metadata."""

    data: np.ndarray
    timestamp: float
    exposure_us: float
    gain_db: float
    frame_id: int
    bit_depth: int


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics and OpenCV (Brown-Conrady) distortion of a calibrated camera."""

    camera_matrix: np.ndarray  # 3x3, pixels
    dist_coeffs: np.ndarray  # (k1, k2, p1, p2, k3), OpenCV order
    width: int
    height: int


def field_of_view_deg(sensor_mm: float, focal_mm: float) -> float:
    """Full angle a sensor side of `sensor_mm` spans behind an objective of `focal_mm`."""
    return float(np.degrees(2.0 * np.arctan(sensor_mm / (2.0 * focal_mm))))


def pixel_ifov_arcsec(pixel_pitch_mm: float, focal_mm: float) -> float:
    """Angle one pixel subtends (small-angle: pitch / f), in arcseconds."""
    return float(np.degrees(pixel_pitch_mm / focal_mm) * 3600.0)


@dataclass(frozen=True)
class CameraOptics:
    """A camera's optical description: objective focal length and F#, sensor pixels and pitch.

    What the facility design needs of a camera (paper section 4: FoV, pupil, IFoV). A camera
    preset is one (hardware.presets.CameraPreset); the core may build one for a custom camera.
    """

    focal_length_mm: float
    f_number: float
    width: int  # pixels
    height: int  # pixels; the sensor's short side, which the screen's short side fills
    pixel_pitch_mm: float

    def __post_init__(self) -> None:
        for key in ("focal_length_mm", "f_number", "pixel_pitch_mm", "width", "height"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise SettingError(
                    f"camera optics: {key} must be a positive number, got {value!r}; "
                    "fix the camera preset or the camera entered"
                )
        for key in ("width", "height"):
            if int(getattr(self, key)) != getattr(self, key):
                raise SettingError(
                    f"camera optics: {key} is a pixel count, got {getattr(self, key)!r}; "
                    "give a whole number of pixels"
                )

    @property
    def sensor_width_mm(self) -> float:
        return self.width * self.pixel_pitch_mm

    @property
    def sensor_height_mm(self) -> float:
        return self.height * self.pixel_pitch_mm

    @property
    def fov_deg(self) -> float:
        """Full FoV across the sensor's height (the FoV the facility is designed for)."""
        return field_of_view_deg(self.sensor_height_mm, self.focal_length_mm)

    @property
    def pupil_mm(self) -> float:
        """Entrance pupil diameter, f / F#."""
        return self.focal_length_mm / self.f_number

    @property
    def ifov_rad(self) -> float:
        """Angle one pixel subtends (small-angle: pitch / f)."""
        return self.pixel_pitch_mm / self.focal_length_mm

    @property
    def ifov_arcsec(self) -> float:
        return pixel_ifov_arcsec(self.pixel_pitch_mm, self.focal_length_mm)


@dataclass(frozen=True)
class TemperatureReading:
    celsius: float
    timestamp: float


@dataclass(frozen=True)
class LensSystemSpec:
    """A lens system as a bench profile names it: an equivalent thin lens plus its parts."""

    focal_mm: float
    radius_mm: float
    parts: tuple[str, ...] = ()
    gaps_mm: tuple[float, ...] = ()


@dataclass(frozen=True)
class FacilityOptics:
    """The nominal optical design of a bench (what the operator believes is mounted)."""

    collimator: LensSystemSpec
    relay: LensSystemSpec | None  # None for a collimator-only (single-lens) facility
    design_fov_deg: float
    camera_preset: str
    # mm (or "N%" of the screen's short side) the screen's image overfills the sensor by on each
    # side; None: the mounting tolerance budget (hardware.coverage)
    coverage_margin_mm: float | str | None = None
    design: str | None = None  # the design file naming the lenses (resources/designs), if any


@dataclass(frozen=True)
class RadiometricCurve:
    """A display's DN -> relative radiance curve, radiance = (DN / DN_max) ** gamma in [0, 1].

    Every display driver carries its nominal curve as `display.radiometry`; compensation maps a
    wanted relative intensity to DN with `dn_for`. A real panel departs slightly from it.
    """

    gamma: float
    bit_depth: int

    @property
    def dn_max(self) -> int:
        return (1 << self.bit_depth) - 1

    def radiance(self, dn: np.ndarray | float) -> np.ndarray:
        return (np.asarray(dn, dtype=np.float64) / self.dn_max) ** self.gamma

    def dn_for(self, intensity: np.ndarray | float) -> np.ndarray:
        """The DN (rounded) whose nominal radiance is the relative intensity, clipped to [0, 1]."""
        level = np.clip(np.asarray(intensity, dtype=np.float64), 0.0, 1.0) ** (1.0 / self.gamma)
        return np.rint(level * self.dn_max).astype(np.uint8 if self.bit_depth <= 8 else np.uint16)


@runtime_checkable
class DisplayCurve(Protocol):
    """What callers need of a DN -> relative radiance curve: the nominal RadiometricCurve or a
    measured one (the core's radiometry.DisplayResponse)."""

    @property
    def bit_depth(self) -> int: ...

    @property
    def dn_max(self) -> int: ...

    def radiance(self, dn: np.ndarray | float) -> np.ndarray:
        """Relative radiance (1 at DN max) of these DN."""

    def dn_for(self, intensity: np.ndarray | float) -> np.ndarray:
        """The nearest DN (uint8/uint16) of each relative intensity, clipped to [0, 1]."""


@runtime_checkable
class Display(Protocol):
    name: str
    width: int
    height: int
    pixel_pitch_mm: float
    bit_depth: int
    frame_counter: int
    brightness: float  # the panel's luminance setting, relative to its full setting
    brightness_control: bool  # whether set_brightness can change it

    def show(self, frame: np.ndarray) -> None:
        """Show an exact-size (height, width) uint8/uint16 frame; FrameFormatError otherwise."""

    def set_brightness(self, level: float) -> None:
        """Set the luminance (0 < level <= 1 of full) that every DN's radiance scales with;
        HardwareError when the panel has no such control or the level is outside."""

    def current_frame(self) -> np.ndarray: ...

    def close(self) -> None: ...


# The GUI supplies this for manual stages: (stage name, target mm) -> position the operator
# confirms, or None when the operator cancels.
OperatorPrompt = Callable[[str, float], "float | None"]


@runtime_checkable
class Stage(Protocol):
    name: str
    kind: Literal["motorised", "manual"]
    limits_mm: tuple[float, float]

    @property
    def position_mm(self) -> float: ...

    @property
    def is_moving(self) -> bool: ...

    def move_to(self, target_mm: float) -> None:
        """Start a move; SoftLimitError before anything moves when target is out of limits."""

    def move_by(self, delta_mm: float) -> None: ...

    def home(self) -> None: ...

    def stop(self) -> None: ...

    def wait(self, timeout_s: float | None = None) -> None: ...


@runtime_checkable
class Camera(Protocol):
    name: str
    width: int
    height: int
    pixel_pitch_mm: float
    bit_depth: int
    exposure_range_us: tuple[float, float]
    gain_range_db: tuple[float, float]
    intrinsics: CameraIntrinsics

    @property
    def exposure_us(self) -> float: ...

    def set_exposure(self, exposure_us: float) -> None: ...

    @property
    def gain_db(self) -> float: ...

    def set_gain(self, gain_db: float) -> None: ...

    def grab(self, timeout_s: float = 5.0) -> Frame:
        """One frame; DeviceLostError when the camera went away."""

    def start_stream(self, on_frame: Callable[[Frame], None]) -> None: ...

    def stop_stream(self) -> None: ...

    @property
    def is_streaming(self) -> bool: ...

    @property
    def stream_error(self) -> HardwareError | None:
        """Why the last stream ended by itself (e.g. DeviceLostError); None while it runs."""

    def close(self) -> None: ...


@runtime_checkable
class TemperatureProbe(Protocol):
    name: str

    def read(self) -> TemperatureReading: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class RadiometerReading:
    """Optical power through a radiometer's aperture (at the camera pupil on a bench)."""

    watts: float
    aperture_mm: float  # diameter of the aperture the power is collected through
    wavelength_nm: float  # the wavelength the sensor's responsivity is corrected for
    timestamp: float

    @property
    def irradiance_w_m2(self) -> float:
        """Mean irradiance over the aperture, W/m^2."""
        return self.watts / (np.pi * (self.aperture_mm * 0.5e-3) ** 2)


@runtime_checkable
class Radiometer(Protocol):
    """A power meter whose sensor sits at the camera pupil, behind an aperture of the pupil's
    size (the camera taken off, or the light split off before it)."""

    name: str
    aperture_mm: float

    @property
    def wavelength_nm(self) -> float: ...

    def set_wavelength(self, wavelength_nm: float) -> None:
        """Correct the sensor's responsivity for this wavelength; SettingError outside the
        sensor's range."""

    def read(self) -> RadiometerReading:
        """One (averaged) reading; DeviceLostError / DeviceTimeoutError when the meter went away
        or did not answer."""

    def zero(self) -> None:
        """Take what the sensor sees now as zero (dark zero: block the light first)."""

    def close(self) -> None: ...


@runtime_checkable
class BenchClock(Protocol):
    """A bench's time in seconds: real hardware's wall clock, or the twin's simulated one."""

    def now(self) -> float: ...

    def wait(self, seconds: float, cancel: threading.Event | None = None) -> None:
        """Let time pass (sleep on hardware, jump ahead on the twin); OperationCancelledError
        when `cancel` is set meanwhile."""


class WallClock:
    """Real hardware's clock: Unix seconds, the time frames and probe readings are stamped in."""

    def now(self) -> float:
        return time.time()

    def wait(self, seconds: float, cancel: threading.Event | None = None) -> None:
        if cancel is None:
            time.sleep(max(0.0, seconds))
        elif cancel.wait(max(0.0, seconds)):
            raise OperationCancelledError("cancelled while waiting on the bench")


STAGE_ROLES = ("screen", "relay", "collimator", "camera")
# optional: the screen mount's lateral axes (mm; + moves the screen along its pixel rows x,
# columns y), which centre the screen's image on the sensor (retina_gui.core.centring)
CENTRING_ROLES = ("screen_x", "screen_y")


@dataclass
class Bench:
    """Every device of a facility, built from a bench profile."""

    name: str
    display: Display
    camera: Camera
    stages: dict[str, Stage]
    probe: TemperatureProbe
    optics: FacilityOptics
    profile_path: str = ""
    settings: dict = field(default_factory=dict)
    radiometer: Radiometer | None = None  # the profile's optional [radiometer]
    clock: BenchClock = field(default_factory=WallClock)
    # [display] settle_ms of the profile in seconds; None ("auto"): measured by measure_settle
    settle_s: float | None = None
    # how an "auto" settle time is measured (a profile's bench: hardware.latency's blink test)
    measure_settle: Callable[[Bench], float] | None = None

    def wait(self, seconds: float, cancel: threading.Event | None = None) -> None:
        """Let `seconds` pass on the bench's clock (the twin's time jumps ahead)."""
        self.clock.wait(seconds, cancel)

    def settle_time(self) -> float:
        """Seconds from a display's show() until a grab holds only the new frame: the profile's
        [display] settle_ms, else this bench's measured settle time (measure_settle)."""
        if self.settle_s is not None:
            return self.settle_s
        if self.measure_settle is None:
            raise HardwareError(
                f"bench '{self.name}' has no settle time: give it settle_s, or open it from a "
                'profile ([display] settle_ms, or "auto" to measure it)'
            )
        return self.measure_settle(self)

    def show(self, frame: np.ndarray, cancel: threading.Event | None = None) -> None:
        """Show a display frame and wait the settle time, so the next grab holds it alone."""
        settle_s = self.settle_time()
        self.display.show(frame)
        self.wait(settle_s, cancel)

    def close(self) -> None:
        """Close every device, stages included when their driver holds a connection."""
        for stage in self.stages.values():
            close = getattr(stage, "close", None)
            if close is not None:
                close()
        for device in (self.display, self.camera, self.probe):
            device.close()
        if self.radiometer is not None:
            self.radiometer.close()
