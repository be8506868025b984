"""Bench profiles (resources/benches/*.toml) -> a Bench of live devices.

A profile names each device's driver and its settings: [display], [camera], [stages.<role>] for the
four roles (screen, relay, collimator, camera) and [probe], plus [optics] (the nominal design) and,
for simulated devices, [sim]. Unknown keys, missing devices and bad values raise ProfileError naming
the file, the key and the fix. Real drivers import their libraries only when a profile uses them.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hardware.base import (
    STAGE_ROLES,
    Bench,
    FacilityOptics,
    HardwareError,
    LensSystemSpec,
    OperatorPrompt,
    ProfileError,
)
from hardware.config import Section, one_of, positive, read_toml, resource_file
from hardware.presets import CameraPreset, load_camera_preset


@dataclass
class BuildContext:
    """What device builders share while a profile is being opened."""

    path: Path
    root: Section
    optics: FacilityOptics
    preset: CameraPreset
    seed: int | None
    operator: OperatorPrompt | None
    opened: list[Any] = field(default_factory=list)  # devices to close if a later one fails
    sim: Any = None  # hardware.sim.builder.SimBuilder when a device is simulated


DeviceBuilder = Callable[[Section, BuildContext, str], Any]


def _sim_builder(ctx: BuildContext):
    if ctx.sim is None:
        from hardware.sim.builder import SimBuilder

        ctx.sim = SimBuilder(ctx)
    return ctx.sim


def _sim_display(section: Section, ctx: BuildContext, role: str):
    return _sim_builder(ctx).display(section)


def _sim_camera(section: Section, ctx: BuildContext, role: str):
    return _sim_builder(ctx).camera(section)


def _sim_stage(section: Section, ctx: BuildContext, role: str):
    return _sim_builder(ctx).stage(section, role)


def _sim_probe(section: Section, ctx: BuildContext, role: str):
    return _sim_builder(ctx).probe(section)


def _manual_stage(section: Section, ctx: BuildContext, role: str):
    from hardware.drivers.manual_stage import ManualStage

    limits = section.floats("limits_mm", 2)
    return ManualStage(
        name=section.get("name", str, role),
        limits_mm=limits,
        position_mm=section.get("position_mm", float, limits[0]),
        home_mm=section.get("home_mm", float, limits[0]),
        operator=ctx.operator,
    )


DRIVERS: dict[str, dict[str, DeviceBuilder]] = {
    "display": {"sim": _sim_display},
    "camera": {"sim": _sim_camera},
    "stage": {"sim": _sim_stage, "manual": _manual_stage},
    "probe": {"sim": _sim_probe},
}


def register_driver(kind: str, driver: str, builder: DeviceBuilder) -> None:
    """Add a driver under a name profiles can use (real drivers register themselves on import)."""
    DRIVERS[kind][driver] = builder


def _build(kind: str, section: Section, ctx: BuildContext, role: str) -> Any:
    driver = section.get("driver", str, check=one_of(DRIVERS[kind]))
    device = DRIVERS[kind][driver](section, ctx, role)
    ctx.opened.append(device)
    section.done()
    return device


def _lens_system(section: Section) -> LensSystemSpec:
    spec = LensSystemSpec(
        focal_mm=section.get("focal_mm", float, check=positive),
        radius_mm=section.get("radius_mm", float, check=positive),
        parts=tuple(section.get("parts", list, [])),
        gaps_mm=section.floats("gaps_mm", default=()),
    )
    section.done()
    return spec


def _optics(root: Section) -> tuple[FacilityOptics, CameraPreset]:
    from hardware.sim.optics import fill_fov_deg

    section = root.table("optics")
    preset = load_camera_preset(section.get("camera_preset", str))
    collimator = _lens_system(section.table("collimator"))
    relay = _lens_system(section.table("relay")) if section.has("relay") else None
    fov = section.get(
        "design_fov_deg",
        float,
        fill_fov_deg(preset.sensor_height_mm, preset.focal_length_mm),
        check=lambda v: None if 0 < v < 90 else "must be in (0, 90)",
    )
    section.done()
    return FacilityOptics(collimator, relay, fov, preset.name), preset


def load_bench(
    profile: str = "sim", seed: int | None = None, operator: OperatorPrompt | None = None
) -> Bench:
    """Open every device of a bench profile (a shipped name such as "sim", or a .toml path).

    seed draws the simulated bench's hidden errors and noise (None: fresh entropy); operator is the
    GUI's prompt for manual stages. Raises ProfileError for a malformed profile and
    DeviceNotFoundError when a real device is absent.
    """
    path = resource_file("benches", profile)
    root = Section(path, "", read_toml(path))
    name = root.get("name", str)
    root.get("description", str, "")
    optics, preset = _optics(root)
    ctx = BuildContext(path, root, optics, preset, seed, operator)
    try:
        display = _build("display", root.table("display"), ctx, "display")
        stages_t = root.table("stages")
        missing = [role for role in STAGE_ROLES if not stages_t.has(role)]
        if optics.relay is None and "relay" in missing:
            missing.remove("relay")
        if missing:
            raise ProfileError(
                f"{path}: [stages] has no {', '.join(missing)} stage; add [stages.<role>] "
                f"tables for the roles {', '.join(STAGE_ROLES)} (a collimator-only facility may "
                "omit the relay)"
            )
        roles = [role for role in STAGE_ROLES if stages_t.has(role)]
        stages = {role: _build("stage", stages_t.table(role), ctx, role) for role in roles}
        stages_t.done()
        probe = _build("probe", root.table("probe"), ctx, "probe")
        camera = _build("camera", root.table("camera"), ctx, "camera")
        settings: dict[str, Any] = {"seed": seed}
        if ctx.sim is not None:
            settings.update(ctx.sim.finish(root, stages, probe))
        elif root.has("sim"):
            raise ProfileError(f"{path}: [sim] is given but no device is simulated; remove it")
        root.done()
    except BaseException:
        for device in reversed(ctx.opened):
            if hasattr(device, "close"):
                with contextlib.suppress(HardwareError):
                    device.close()
        raise
    return Bench(name, display, camera, stages, probe, optics, str(path), settings)
