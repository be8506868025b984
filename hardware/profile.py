"""Bench profiles (resources/benches/*.toml) -> a Bench of live devices.

A profile names each device's driver and its settings: [display], [camera], [stages.<role>] for the
roles screen, relay, collimator, camera, and [probe], plus [optics] (the nominal design), an
optional [radiometer] (a power meter at the camera pupil; `radiometer = "pm100"` is short for a
table with only its driver) and, for simulated devices, [sim]. The whole file is read and checked
before any device opens: unknown keys, missing devices and bad values raise ProfileError naming
the file, the key and the fix. Real drivers import their libraries only when a profile uses them;
an absent device raises DeviceNotFoundError. [display] settle_ms (any driver) is the wait from
show to grab: milliseconds, or "auto" (the default), the bench's measured settle time
(hardware.latency).

Drivers: display sim | qt; camera sim | opencv | genicam; stage sim | apt | manual;
probe sim | serial; radiometer sim | pm100.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hardware.base import (
    CENTRING_ROLES,
    STAGE_ROLES,
    Bench,
    FacilityOptics,
    HardwareError,
    LensSystemSpec,
    OperatorPrompt,
    ProfileError,
    WallClock,
)
from hardware.config import (
    Section,
    non_negative,
    one_of,
    positive,
    read_toml,
    resource_file,
    within,
)
from hardware.coverage import BUDGET, UNCENTRED
from hardware.latency import measured_settle_s
from hardware.presets import CameraPreset, load_camera_preset
from hardware.profile_context import ProfileContext, display_settings
from hardware.twin_optics import TwinOptics, open_twin_optics

Opener = Callable[[], Any]
MAX_SETTLE_MS = 60000


# A parser reads its table (every key) and returns the opener that creates the device.
Parser = Callable[[Section, ProfileContext, str], Opener]


def _sim(method: str) -> Parser:
    def parse(section: Section, ctx: ProfileContext, role: str) -> Opener:
        if ctx.sim is None:
            from hardware.sim.builder import SimBuilder

            ctx.sim = SimBuilder(ctx)
        return getattr(ctx.sim, method)(section, role)

    return parse


def _qt_display(section: Section, ctx: ProfileContext, role: str) -> Opener:
    settings = display_settings(section, "OLED microdisplay")
    screen = section.get("screen", (int, str))

    def open_display() -> Any:
        from hardware.drivers.qt_display import QtDisplay

        return QtDisplay(screen=screen, **settings)

    return open_display


def _opencv_camera(section: Section, ctx: ProfileContext, role: str) -> Opener:
    name = section.get("name", str, f"camera {ctx.preset.name}")
    index = section.get("index", int, 0, check=non_negative)
    options = {
        "exposure_unit_us": section.get("exposure_unit_us", float, 100.0, check=positive),
        "gain_unit_db": section.get("gain_unit_db", float, 1.0, check=positive),
        "frame_rate_hz": section.get("frame_rate_hz", float, 30.0, check=positive),
    }

    def open_camera() -> Any:
        from hardware.drivers.opencv_camera import open_opencv_camera

        return open_opencv_camera(index, name, ctx.preset, **options)

    return open_camera


def _genicam_camera(section: Section, ctx: ProfileContext, role: str) -> Opener:
    name = section.get("name", str, f"camera {ctx.preset.name}")
    cti = section.get("cti", str)
    serial_number = section.get("serial_number", str, None)

    def open_camera() -> Any:
        from hardware.drivers.genicam_camera import open_genicam_camera

        return open_genicam_camera(cti, name, ctx.preset, serial_number)

    return open_camera


def _apt_stage(section: Section, ctx: ProfileContext, role: str) -> Opener:
    from hardware.drivers.apt_stage import COUNTS_PER_MM

    name = section.get("name", str, role)
    serial_number = section.get("serial_number", str)
    limits = _limits(section)
    actuator = section.get("actuator", str, None, check=one_of(COUNTS_PER_MM))
    counts = section.get("counts_per_mm", float, None, check=positive)
    if actuator is None and counts is None:
        raise ProfileError(
            f"{ctx.path}: [{section.where}] give actuator (one of {', '.join(COUNTS_PER_MM)}) "
            "or counts_per_mm"
        )

    def open_stage() -> Any:
        from hardware.drivers.apt_stage import open_apt_stage

        return open_apt_stage(serial_number, name, limits, actuator, counts)

    return open_stage


def _manual_stage(section: Section, ctx: ProfileContext, role: str) -> Opener:
    from hardware.drivers.manual_stage import ManualStage

    if ctx.sim is not None:  # on the simulated facility the stage starts at its paraxial target
        target, default_limits = ctx.sim.stage_defaults(role)
        limits = section.floats("limits_mm", 2, default_limits)
    else:
        limits = _limits(section)
        target = limits[0]
    settings = {
        "name": section.get("name", str, role),
        "limits_mm": limits,
        "position_mm": section.get("position_mm", float, target),
        "home_mm": section.get("home_mm", float, limits[0]),
    }
    return lambda: ManualStage(operator=ctx.operator, **settings)


def _serial_probe(section: Section, ctx: ProfileContext, role: str) -> Opener:
    name = section.get("name", str, "temperature probe")
    port = section.get("port", str)
    baud = section.get("baud", int, 9600, check=positive)

    def open_probe() -> Any:
        from hardware.drivers.serial_probe import open_serial_probe

        return open_serial_probe(port, name, baud)

    return open_probe


def _pm100_radiometer(section: Section, ctx: ProfileContext, role: str) -> Opener:
    from hardware.drivers.pm100 import MAX_AVERAGES

    settings = {
        "name": section.get("name", str, "power meter"),
        "serial_number": section.get("serial_number", str, None),
        # the iris at the camera pupil the sensor sits behind: the pupil unless told
        "aperture_mm": section.get("aperture_mm", float, ctx.preset.pupil_mm, check=positive),
        # Thorlabs' sensors span 185 nm (UV photodiodes) to 25 um (thermal heads)
        "wavelength_nm": section.get("wavelength_nm", float, 550.0, check=within((185, 25000))),
        "averages": section.get("averages", int, 100, check=within((1, MAX_AVERAGES))),
        "timeout_s": section.get("timeout_s", float, 3.0, check=positive),
    }

    def open_radiometer() -> Any:
        from hardware.drivers.pm100 import open_pm100

        return open_pm100(**settings)

    return open_radiometer


def _limits(section: Section) -> tuple[float, float]:
    limits = section.floats("limits_mm", 2)
    if not limits[0] < limits[1]:
        raise ProfileError(
            f"{section.path}: [{section.where}] limits_mm must be [low, high] with low < high"
        )
    return limits


DRIVERS: dict[str, dict[str, Parser]] = {
    "display": {"sim": _sim("display"), "qt": _qt_display},
    "camera": {"sim": _sim("camera"), "opencv": _opencv_camera, "genicam": _genicam_camera},
    "stage": {"sim": _sim("stage"), "apt": _apt_stage, "manual": _manual_stage},
    "probe": {"sim": _sim("probe"), "serial": _serial_probe},
    "radiometer": {"sim": _sim("radiometer"), "pm100": _pm100_radiometer},
}


def _settle_check(value: Any) -> str | None:
    if value == "auto" or not isinstance(value, str) and 0 <= value <= MAX_SETTLE_MS:
        return None
    return f'must be "auto" (measured) or milliseconds in 0..{MAX_SETTLE_MS}'


def _settle_s(section: Section) -> float | None:
    """[display] settle_ms, in seconds: from show() until a grab holds only the new frame; None
    for "auto", the bench's measured settle time (hardware.latency)."""
    value = section.get("settle_ms", (int, float, str), "auto", check=_settle_check)
    return None if value == "auto" else float(value) * 1e-3


def _parse(kind: str, section: Section, ctx: ProfileContext, role: str) -> Opener:
    driver = section.get("driver", str, check=one_of(DRIVERS[kind]))
    opener = DRIVERS[kind][driver](section, ctx, role)
    section.done()
    ctx.drivers[f"stage.{role}" if kind == "stage" else kind] = driver
    return opener


def _lens_system(section: Section) -> LensSystemSpec:
    spec = LensSystemSpec(
        focal_mm=section.get("focal_mm", float, check=positive),
        radius_mm=section.get("radius_mm", float, check=positive),
        parts=tuple(section.get("parts", list, [])),
        gaps_mm=section.floats("gaps_mm", default=()),
    )
    section.done()
    return spec


def _optics(root: Section) -> tuple[FacilityOptics, CameraPreset, TwinOptics | None]:
    section = root.table("optics")
    name = section.get("camera_preset", str)
    try:
        preset = load_camera_preset(name)
    except ProfileError as error:
        raise ProfileError(f"{root.path}: [optics] camera_preset: {error}") from None
    design = section.get("design", str, None)
    traced = None
    if design is not None:  # the lenses are the design's: the profile does not restate them
        for key in ("relay", "collimator"):
            if section.has(key):
                raise ProfileError(
                    f"{root.path}: [optics.{key}] and [optics] design = {design!r} both name "
                    f"the lenses; remove [optics.{key}] (the design file holds them)"
                )
        try:
            traced = open_twin_optics(design, preset)
        except (HardwareError, ValueError, OSError) as error:
            raise ProfileError(f"{root.path}: [optics] design: {error}") from None
        collimator, relay = traced.collimator, traced.relay
    else:
        collimator = _lens_system(section.table("collimator"))
        relay = _lens_system(section.table("relay")) if section.has("relay") else None
    fov = section.get(
        "design_fov_deg",
        float,
        preset.fov_deg,
        check=lambda v: None if 0 < v < 90 else "must be in (0, 90)",
    )
    margin = section.get("coverage_margin_mm", (int, float, str), None, check=_margin_problem)
    section.done()
    return FacilityOptics(collimator, relay, fov, preset.name, margin, design), preset, traced


def _margin_problem(value: float | str) -> str | None:
    """A coverage margin: mm >= 0, "N%" of the screen's short side with 0 <= N < 50, "budget"
    (what centring leaves under the mounting tolerance budget) or "uncentred" (its worst case)."""
    if value in (BUDGET, UNCENTRED):
        return None
    text = str(value).strip()
    share = text.endswith("%")
    try:
        number = float(text[:-1] if share else text)
    except ValueError:
        number = math.nan
    if math.isfinite(number) and number >= 0 and (not share or number < 50):
        return None
    return (
        'must be mm >= 0, a share of the screen\'s short side such as "5%", "budget" or "uncentred"'
    )


@dataclass
class ParsedProfile:
    """A checked profile whose devices are not open yet."""

    name: str
    ctx: ProfileContext
    # "display", "stage.<role>", "probe", "camera" and "radiometer" (when given) in opening order
    openers: dict[str, Opener]
    settle_s: float | None = None  # [display] settle_ms in seconds; None: "auto" (measured)

    def summary(self) -> dict[str, Any]:
        return {"name": self.name, "path": str(self.ctx.path), "drivers": dict(self.ctx.drivers)}


def parse_profile(
    profile: str = "sim",
    seed: int | None = None,
    operator: OperatorPrompt | None = None,
    nominal: bool = False,
) -> ParsedProfile:
    """Read and check a whole profile without opening any device (nominal: load_bench's)."""
    path = resource_file("benches", profile)
    root = Section(path, "", read_toml(path))
    name = root.get("name", str)
    root.get("description", str, "")
    optics, preset, traced = _optics(root)
    ctx = ProfileContext(path, root, optics, preset, seed, operator, nominal=nominal)
    ctx.twin_optics = traced
    display = root.table("display")
    settle_s = _settle_s(display)
    openers = {"display": _parse("display", display, ctx, "display")}
    stages = root.table("stages")
    missing = [role for role in STAGE_ROLES if not stages.has(role)]
    if optics.relay is None and "relay" in missing:
        missing.remove("relay")
    if missing:
        raise ProfileError(
            f"{path}: [stages] has no {', '.join(missing)} stage; add [stages.<role>] tables for "
            f"the roles {', '.join(STAGE_ROLES)} (a collimator-only facility may omit the relay)"
        )
    for role in (*STAGE_ROLES, *CENTRING_ROLES):
        if stages.has(role):
            openers[f"stage.{role}"] = _parse("stage", stages.table(role), ctx, role)
    stages.done()
    openers["probe"] = _parse("probe", root.table("probe"), ctx, "probe")
    openers["camera"] = _parse("camera", root.table("camera"), ctx, "camera")
    if root.has("radiometer"):  # after the camera: the simulated one reads the camera's twin
        if isinstance(root.data["radiometer"], str):
            root.data["radiometer"] = {"driver": root.data["radiometer"]}
        openers["radiometer"] = _parse("radiometer", root.table("radiometer"), ctx, "radiometer")
    if ctx.sim is not None:
        ctx.sim.check(root)
    elif root.has("sim"):
        raise ProfileError(f"{path}: [sim] is given but no device is simulated; remove it")
    root.done()
    return ParsedProfile(name, ctx, openers, settle_s)


def load_bench(
    profile: str = "sim",
    seed: int | None = None,
    operator: OperatorPrompt | None = None,
    nominal: bool = False,
) -> Bench:
    """Open every device of a bench profile (a shipped name such as "sim", or a .toml path).

    seed draws the simulated bench's hidden errors and noise (None: the profile's [sim] seed, or
    hardware.sim.builder.DEFAULT_SEED, so a simulated bench is one bench); operator is the
    GUI's prompt for manual stages; nominal opens a simulated bench without hidden errors (its
    truth is the nominal design's). ProfileError for a malformed profile (nothing is opened),
    DeviceNotFoundError when a real device is absent (those already open are closed again).
    """
    parsed = parse_profile(profile, seed, operator, nominal)
    if nominal and parsed.ctx.sim is None:
        raise ProfileError(
            f"{parsed.ctx.path}: only a simulated bench can be opened nominal (without hidden "
            "errors); open a sim profile"
        )
    opened: dict[str, Any] = {}
    try:
        for key, opener in parsed.openers.items():
            opened[key] = opener()
        stages = {key[6:]: dev for key, dev in opened.items() if key.startswith("stage.")}
        settings: dict[str, Any] = {"seed": seed, "drivers": dict(parsed.ctx.drivers)}
        if parsed.ctx.sim is not None:
            settings.update(parsed.ctx.sim.connect(stages, opened["probe"]))
    except BaseException:
        for device in reversed(opened.values()):
            with contextlib.suppress(HardwareError, AttributeError):
                device.close()
        raise
    return Bench(
        parsed.name,
        opened["display"],
        opened["camera"],
        stages,
        opened["probe"],
        parsed.ctx.optics,
        str(parsed.ctx.path),
        settings,
        opened.get("radiometer"),
        clock=WallClock() if parsed.ctx.sim is None else parsed.ctx.sim.clock,
        settle_s=parsed.settle_s,
        measure_settle=measured_settle_s,
    )
