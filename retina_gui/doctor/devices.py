"""The bench's devices as this machine sees them: USB devices and whether this user may open
them, serial ports, the profile's stage controllers, camera and probe, GenTL producers, and
OpenCV's camera backends. Nothing is opened: device nodes are checked by their permissions."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from serial.tools.list_ports import comports

from hardware.drivers.usb_discovery import (
    FTDI_VENDOR,
    THORLABS_APT_PRODUCT,
    UsbDevice,
    list_usb_devices,
)
from retina_gui.doctor.report import Check, problem

DEV = Path("/dev")
INSTALL_SCRIPT = Path(__file__).resolve().parents[2] / "packaging" / "install-linux.sh"
GENTL_VARIABLE = "GENICAM_GENTL64_PATH" if sys.maxsize > 2**32 else "GENICAM_GENTL32_PATH"


def permission_fix() -> str:
    """How this user gets the bench's devices: the udev rules and groups of install-linux.sh."""
    script = (
        INSTALL_SCRIPT
        if INSTALL_SCRIPT.is_file()
        else "the workbench source's packaging/install-linux.sh"
    )
    return (
        f"run {script} (it installs the udev rules with sudo and adds you to the plugdev, "
        "dialout and video groups), then log out and in"
    )


def may_open(node: Path) -> bool:
    """Whether this user may read and write the device node."""
    return os.access(node, os.R_OK | os.W_OK)


def usb_node(device: UsbDevice) -> Path | None:
    """/dev/bus/usb/BBB/DDD of a device, when its bus and address are known."""
    if device.bus is None or device.address is None:
        return None
    return DEV / "bus" / "usb" / f"{device.bus:03d}" / f"{device.address:03d}"


def _find_usb() -> tuple[list[Any], str | None]:
    import usb.core

    try:
        return list(usb.core.find(find_all=True)), None
    except usb.core.NoBackendError:
        return [], "pyusb finds no libusb here, so USB devices cannot be listed"


def usb_check(needed: bool) -> Check:
    """The known stage controllers, cameras and power meters on USB, each with whether this user
    may open it."""
    raw, why_not = _find_usb()
    if why_not is not None:
        fix = "install libusb (Debian/Ubuntu: sudo apt-get install libusb-1.0-0)"
        return Check("usb_devices", "warn", why_not, fix, needed)
    found = list_usb_devices(lambda: raw)
    closed = [d for d in found if (node := usb_node(d)) is not None and not may_open(node)]
    listed = ", ".join(
        f"{d.vendor} {d.kind} {d.vendor_id:04x}:{d.product_id:04x} at {usb_node(d)}"
        + (" (no permission)" if d in closed else "")
        for d in found
    )
    detail = f"{len(found)} known device(s): {listed or 'none'}"
    if closed:
        return Check("usb_devices", problem(needed), detail, permission_fix(), needed)
    return Check("usb_devices", "ok", detail, "", needed)


def _usb_ports() -> list[Any]:
    return [port for port in comports() if port.vid is not None]


def _port_text(port: Any) -> str:
    return f"{port.device} ({port.vid:04x}:{port.pid:04x}, serial {port.serial_number})"


def serial_check(needed: bool) -> Check:
    """The USB serial ports and whether this user may open them."""
    ports = _usb_ports()
    closed = [p for p in ports if not may_open(Path(p.device))]
    listed = ", ".join(_port_text(p) + (" (no permission)" if p in closed else "") for p in ports)
    detail = f"{len(ports)} USB serial port(s): {listed or 'none'}"
    if closed:
        return Check("serial_ports", problem(needed), detail, permission_fix(), needed)
    return Check("serial_ports", "ok", detail, "", needed)


def apt_stage_check(role: str, serial_number: str, profile: str) -> Check:
    """The APT controller of a stage: its FTDI serial port (by serial number) and its access."""
    name = f"stage.{role}"
    ports = _usb_ports()
    match = [p for p in ports if p.serial_number == serial_number]
    if not match:
        seen = [p for p in ports if (p.vid, p.pid) == (FTDI_VENDOR, THORLABS_APT_PRODUCT)]
        detail = (
            f"no APT controller with serial number {serial_number} is connected (APT "
            f"controllers seen: {', '.join(map(_port_text, seen)) or 'none'})"
        )
        fix = (
            f"plug in and power the controller with serial number {serial_number}, or correct "
            f"serial_number in [stages.{role}] of {profile}"
        )
        return Check(name, "fail", detail, fix, True)
    port = match[0]
    if not may_open(Path(port.device)):
        return Check(name, "fail", f"{_port_text(port)}: no permission", permission_fix(), True)
    return Check(name, "ok", f"APT controller at {_port_text(port)}", "", True)


def pm100_check(serial_number: str | None, profile: str) -> Check:
    """The power meter of [radiometer]: a Thorlabs PM100-series console on USB (the one with
    this serial number, or the only one), open to this user."""
    raw, why_not = _find_usb()
    if why_not is not None:
        fix = "install libusb (Debian/Ubuntu: sudo apt-get install libusb-1.0-0)"
        return Check("radiometer", "fail", why_not, fix, True)
    meters = [d for d in list_usb_devices(lambda: raw) if d.kind == "radiometer"]
    seen = ", ".join(f"{d.vendor} (serial {d.serial_number})" for d in meters) or "none"
    match = [d for d in meters if serial_number in (None, d.serial_number)]
    if len(match) != 1:
        wanted = f" with serial number {serial_number}" if serial_number else ""
        if match:
            detail, fix = f"several power meters: {seen}", "give serial_number in [radiometer]"
        else:
            detail = f"no Thorlabs PM100-series power meter{wanted} (seen: {seen})"
            fix = f"plug in and switch on the console, or correct [radiometer] of {profile}"
        return Check("radiometer", "fail", detail, fix, True)
    meter, node = match[0], usb_node(match[0])
    where = f"{meter.vendor} (serial {meter.serial_number}) at {node}"
    if node is not None and not may_open(node):
        return Check("radiometer", "fail", f"{where}: no permission", permission_fix(), True)
    return Check("radiometer", "ok", where, "", True)


def serial_probe_check(port: str, profile: str) -> Check:
    """The temperature probe's serial port: listed (a /dev/serial/by-id link counts as its
    port), and open to this user."""
    node = Path(port)
    ports = comports()
    if os.path.realpath(node) not in {os.path.realpath(p.device) for p in ports}:
        seen = ", ".join(p.device for p in ports) or "none"
        detail = f"no serial port {port} (ports seen: {seen})"
        fix = f"plug the probe in, or correct port in [probe] of {profile}"
        return Check("probe", "fail", detail, fix, True)
    if not may_open(node):
        return Check("probe", "fail", f"{port}: no permission", permission_fix(), True)
    return Check("probe", "ok", f"serial port {port}", "", True)


def opencv_camera_check(index: int, profile: str) -> Check:
    """The OpenCV camera's V4L2 node /dev/video<index> (Linux): there, and open to this user."""
    if sys.platform != "linux":
        return Check("camera", "ok", f"camera index {index} (opened by OpenCV)", "", True)
    node = DEV / f"video{index}"
    if not node.exists():
        seen = ", ".join(sorted(p.name for p in DEV.glob("video*"))) or "none"
        detail = f"no camera at {node} (video devices: {seen})"
        fix = f"connect the camera, or correct index in [camera] of {profile}"
        return Check("camera", "fail", detail, fix, True)
    if not may_open(node):
        return Check("camera", "fail", f"{node}: no permission", permission_fix(), True)
    return Check("camera", "ok", f"V4L2 camera at {node}", "", True)


def genicam_camera_check(cti: str, profile: str) -> Check:
    """The GenICam camera's GenTL producer file (the camera itself opens only through it)."""
    if not Path(cti).is_file():
        detail = f"GenTL producer {cti} not found"
        fix = (
            "install the camera vendor's GenTL producer and give its .cti path as cti in "
            f"[camera] of {profile}"
        )
        return Check("camera", "fail", detail, fix, True)
    return Check("camera", "ok", f"GenTL producer {cti}", "", True)


def producers(directories: Iterable[str]) -> list[Path]:
    """The .cti files in the given directories."""
    return sorted(cti for d in directories if d for cti in Path(d).glob("*.cti"))


def gentl_check() -> Check:
    """The GenTL producers on GENICAM_GENTL64_PATH (a profile names its producer's file, so
    none is needed; a vendor's installer puts its producer there)."""
    value = os.environ.get(GENTL_VARIABLE)
    fix = f"for a GenICam camera, install its vendor's GenTL producer (it sets {GENTL_VARIABLE})"
    if not value:
        return Check("gentl_producers", "warn", f"{GENTL_VARIABLE} is not set", fix)
    found = producers(value.split(os.pathsep))
    if not found:
        return Check("gentl_producers", "warn", f"no .cti file in {GENTL_VARIABLE}={value}", fix)
    listed = ", ".join(map(str, found))
    return Check("gentl_producers", "ok", f"{len(found)} producer(s): {listed}")


def opencv_check(needed: bool) -> Check:
    """OpenCV's camera backends (V4L2 is the one that opens a UVC camera on Linux)."""
    import cv2.videoio_registry as registry

    names = [registry.getBackendName(b) for b in registry.getCameraBackends()]
    detail = f"camera backends: {', '.join(names) or 'none'}"
    if sys.platform == "linux" and "V4L2" not in names:
        fix = "pip install --force-reinstall opencv-python-headless (its wheels carry V4L2)"
        return Check("opencv_backends", problem(needed), detail + "; no V4L2", fix, needed)
    return Check("opencv_backends", "ok", detail, "", needed)
