"""Every check of `retina doctor` for one bench profile, and whether the profile can run here."""

from __future__ import annotations

import platform
from typing import Any

from hardware.config import Section
from hardware.profile import ParsedProfile
from hardware.profile_context import display_settings
from retina_gui import __version__
from retina_gui.doctor import devices, machine, qt
from retina_gui.doctor.report import Check


def _display(parsed: ParsedProfile, is_qt: bool) -> qt.DisplayWanted:
    table = parsed.ctx.root.data["display"]
    settings = display_settings(Section(parsed.ctx.path, "display", table), "")
    return qt.DisplayWanted(
        settings["width"], settings["height"], table["screen"] if is_qt else None
    )


def device_checks(parsed: ParsedProfile) -> list[Check]:
    """One check per real device of the profile that this machine should show (a manual stage
    and simulated devices have none)."""
    data, drivers, profile = parsed.ctx.root.data, parsed.ctx.drivers, str(parsed.ctx.path)
    checks = []
    for role, table in data["stages"].items():
        if drivers[f"stage.{role}"] == "apt":
            checks.append(devices.apt_stage_check(role, table["serial_number"], profile))
    if drivers["camera"] == "opencv":
        checks.append(devices.opencv_camera_check(data["camera"].get("index", 0), profile))
    elif drivers["camera"] == "genicam":
        checks.append(devices.genicam_camera_check(data["camera"]["cti"], profile))
    if drivers["probe"] == "serial":
        checks.append(devices.serial_probe_check(data["probe"]["port"], profile))
    if drivers.get("radiometer") == "pm100":
        checks.append(devices.pm100_check(data["radiometer"].get("serial_number"), profile))
    return checks


def run_doctor(parsed: ParsedProfile) -> dict[str, Any]:
    """Every check for the checked (not opened) profile; `ok` is False when one it needs fails."""
    drivers = parsed.ctx.drivers
    is_qt = drivers["display"] == "qt"
    serial_used = "apt" in drivers.values() or drivers["probe"] == "serial"
    about = f"retina-workbench {__version__}, Python {platform.python_version()}"
    checks = [
        Check("workbench", "ok", f"{about} on {platform.platform()}"),
        qt.plugin_check(is_qt),
        qt.screens_check(_display(parsed, is_qt), is_qt, str(parsed.ctx.path)),
        devices.usb_check(drivers["camera"] == "genicam" or drivers.get("radiometer") == "pm100"),
        devices.serial_check(serial_used),
        *device_checks(parsed),
        devices.gentl_check(),
        devices.opencv_check(drivers["camera"] == "opencv"),
        machine.disk_check(),
        machine.clock_check(),
    ]
    return {
        "ok": not any(c.needed and c.status == "fail" for c in checks),
        "bench": parsed.name,
        "profile": str(parsed.ctx.path),
        "checks": [c.as_dict() for c in checks],
    }
