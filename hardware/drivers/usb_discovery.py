"""USB discovery (pyusb): devices a bench profile could use, by known vendor/product ids."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

FTDI_VENDOR = 0x0403
THORLABS_APT_PRODUCT = 0xFAF0  # FTDI chip programmed by Thorlabs for APT controllers
THORLABS_VENDOR = 0x1313
# Thorlabs' USBTMC power meter consoles (hardware.drivers.pm100)
PM100_PRODUCTS = {
    0x8072: "PM100USB",
    0x8075: "PM400",
    0x8078: "PM100D",
    0x8079: "PM100A",
    0x807B: "PM16 series",
    0x807C: "PM16 series",
}

# vendor id -> (vendor, kind of device a profile would use it as)
KNOWN_VENDORS: dict[int, tuple[str, str]] = {
    THORLABS_VENDOR: ("Thorlabs", "camera"),
    0x1E10: ("Teledyne FLIR (Point Grey)", "camera"),
    0x2676: ("Basler", "camera"),
    0x1409: ("IDS Imaging", "camera"),
    0x1AB2: ("Allied Vision", "camera"),
    0x199E: ("The Imaging Source", "camera"),
    0x2A0E: ("Daheng Imaging", "camera"),
}
USB_CLASS_VIDEO = 0x0E


@dataclass(frozen=True)
class UsbDevice:
    vendor_id: int
    product_id: int
    vendor: str
    kind: str  # "stage-controller", "serial", "camera", "radiometer"
    serial_number: str | None
    bus: int | None
    address: int | None

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["vendor_id"], out["product_id"] = f"{self.vendor_id:04x}", f"{self.product_id:04x}"
        return out


def classify(vendor_id: int, product_id: int, device_class: int) -> tuple[str, str] | None:
    """(vendor, kind) of a device a profile could use, or None."""
    if vendor_id == FTDI_VENDOR:
        if product_id == THORLABS_APT_PRODUCT:
            return "Thorlabs APT (FTDI)", "stage-controller"
        return "FTDI", "serial"
    if vendor_id == THORLABS_VENDOR and product_id in PM100_PRODUCTS:
        return f"Thorlabs {PM100_PRODUCTS[product_id]}", "radiometer"
    if vendor_id in KNOWN_VENDORS:
        return KNOWN_VENDORS[vendor_id]
    if device_class == USB_CLASS_VIDEO:
        return "UVC", "camera"
    return None


def serial_number(device: Any) -> str | None:
    """A pyusb device's serial number string; None when it has none or it cannot be read."""
    try:
        return device.serial_number if device.iSerialNumber else None
    except (ValueError, NotImplementedError, OSError):  # access denied, no string descriptor
        return None


def _find_all() -> Iterable[Any]:
    import usb.core

    try:
        return list(usb.core.find(find_all=True))
    except usb.core.NoBackendError:  # no libusb here: nothing can be listed, nothing is there
        return []


def list_usb_devices(find: Callable[[], Iterable[Any]] = _find_all) -> list[UsbDevice]:
    """Known stage controllers, serial adapters, cameras and power meters on USB; [] when there
    are none."""
    found = []
    for device in find():
        match = classify(device.idVendor, device.idProduct, getattr(device, "bDeviceClass", 0))
        if match is None:
            continue
        vendor, kind = match
        found.append(
            UsbDevice(
                device.idVendor,
                device.idProduct,
                vendor,
                kind,
                serial_number(device),
                getattr(device, "bus", None),
                getattr(device, "address", None),
            )
        )
    return found
