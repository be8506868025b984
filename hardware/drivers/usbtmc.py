"""USB Test and Measurement Class (USBTMC 1.0) messages over a device's bulk endpoints (pyusb).

Every bulk transfer starts with a 12-byte header: MsgID, bTag, its inverse (~bTag), a zero byte,
then four bytes of TransferSize (little-endian) and bmTransferAttributes and three more bytes.
DEV_DEP_MSG_OUT (MsgID 1) carries a command of TransferSize bytes with the EOM bit (0x01) on its
last transfer; REQUEST_DEV_DEP_MSG_IN (MsgID 2) asks for a reply of at most TransferSize bytes,
which the device sends on bulk-in behind a DEV_DEP_MSG_IN header (MsgID 2, the request's bTag,
the size it sends, EOM on the reply's last part). A bulk-out transfer is padded with zeros to a
multiple of 4 bytes. bTag counts 1..255 and never takes 0.
"""

from __future__ import annotations

import errno
import struct
from collections.abc import Callable
from typing import Any, Protocol

import usb.core

from hardware.base import DeviceLostError, DeviceNotFoundError, DeviceTimeoutError, HardwareError

DEV_DEP_MSG_OUT = 1
REQUEST_DEV_DEP_MSG_IN = 2
DEV_DEP_MSG_IN = 2
EOM = 0x01
HEADER = struct.Struct("<BBBxIBB2x")  # MsgID, bTag, ~bTag, 0, TransferSize, attributes, TermChar
USBTMC_CLASS, USBTMC_SUBCLASS = 0xFE, 0x03
BULK = 0x02  # bmAttributes & 3 of a bulk endpoint
REPLY_CHUNK = 4096  # bytes asked for per REQUEST_DEV_DEP_MSG_IN
STALE_REPLIES = 4  # replies to earlier (timed-out) requests skipped before giving up
MAX_REPLY = 1 << 20  # no SCPI reply of an instrument the workbench drives is this long


class BulkDevice(Protocol):
    """What the link needs of a USB device (pyusb's usb.core.Device has it)."""

    def write(self, endpoint: int, data: bytes, timeout: int | None = None) -> int: ...

    def read(self, endpoint: int, size: int, timeout: int | None = None) -> Any: ...


def header(msg_id: int, tag: int, size: int, attributes: int = 0) -> bytes:
    """A bulk-out header (bTag 1..255)."""
    return HEADER.pack(msg_id, tag, ~tag & 0xFF, size, attributes, 0)


def dev_dep_msg_out(tag: int, message: bytes) -> bytes:
    """A whole command in one transfer: header with EOM, the bytes, zero padding to 4."""
    data = header(DEV_DEP_MSG_OUT, tag, len(message), EOM) + message
    return data + bytes(-len(data) % 4)


def request_dev_dep_msg_in(tag: int, max_size: int) -> bytes:
    return header(REQUEST_DEV_DEP_MSG_IN, tag, max_size)


class UsbTmcLink:
    """Commands and replies of one USBTMC instrument (`name` as messages call it, e.g.
    "power meter 'pm'"); pyusb errors become HardwareErrors."""

    def __init__(
        self,
        device: BulkDevice,
        out_endpoint: int,
        in_endpoint: int,
        name: str,
        timeout_s: float = 2.0,
        release: Callable[[], None] | None = None,
    ) -> None:
        self._device, self._out, self._in = device, out_endpoint, in_endpoint
        self.name, self.timeout_s = name, timeout_s
        self._release = release
        self._tag = 0

    def _next_tag(self) -> int:
        self._tag = self._tag % 255 + 1
        return self._tag

    def _fail(self, error: usb.core.USBError, doing: str) -> HardwareError:
        if isinstance(error, usb.core.USBTimeoutError) or error.errno == errno.ETIMEDOUT:
            return DeviceTimeoutError(
                f"{self.name} did not answer within {self.timeout_s:g} s while {doing}; "
                "check that it is switched on and its sensor is plugged in, or raise timeout_s "
                "in the profile for long averages"
            )
        return DeviceLostError(
            f"{self.name} went away while {doing} ({error}); check its USB cable, "
            "then reconnect and open the bench again"
        )

    def _write(self, data: bytes, doing: str) -> None:
        try:
            self._device.write(self._out, data, round(self.timeout_s * 1000))
        except usb.core.USBError as error:
            raise self._fail(error, doing) from error

    def _read(self, size: int, doing: str) -> bytes:
        try:
            return bytes(self._device.read(self._in, size, round(self.timeout_s * 1000)))
        except usb.core.USBError as error:
            raise self._fail(error, doing) from error

    def write(self, message: bytes) -> None:
        """Send one command (its terminator included)."""
        self._write(dev_dep_msg_out(self._next_tag(), message), f"sending {message!r}")

    def read(self) -> bytes:
        """The device's reply: REQUEST_DEV_DEP_MSG_IN until a part carries EOM."""
        reply = b""
        while True:
            tag = self._next_tag()
            self._write(request_dev_dep_msg_in(tag, REPLY_CHUNK), "asking for a reply")
            part, eom = self._part(tag)
            reply += part
            if eom:
                return reply
            if len(reply) > MAX_REPLY:
                raise DeviceLostError(
                    f"{self.name} sent over {MAX_REPLY} bytes without ending its reply; "
                    "switch it off and on, then open the bench again"
                )

    def _part(self, tag: int) -> tuple[bytes, bool]:
        """(data, EOM) of the bulk-in reply to request `tag`, skipping replies to older ones."""
        for _ in range(STALE_REPLIES + 1):
            raw = self._read(HEADER.size + REPLY_CHUNK + 3, "reading a reply")
            if len(raw) < HEADER.size:
                raise DeviceLostError(
                    f"{self.name} sent a {len(raw)}-byte transfer, shorter than a USBTMC "
                    "header; reconnect it and open the bench again"
                )
            msg_id, got, inverse, size, attributes, _ = HEADER.unpack_from(raw)
            if msg_id != DEV_DEP_MSG_IN or inverse != ~got & 0xFF:
                raise DeviceLostError(
                    f"{self.name} sent a malformed USBTMC header {raw[:12].hex()}; "
                    "reconnect it and open the bench again"
                )
            data = raw[HEADER.size :]
            while len(data) < size:  # a reply longer than one transfer
                more = self._read(size - len(data) + 3, "reading a reply")
                if not more:
                    raise DeviceLostError(
                        f"{self.name} announced {size} bytes and sent {len(data)}; reconnect it "
                        "and open the bench again"
                    )
                data += more
            if got == tag:
                return data[:size], bool(attributes & EOM)
        raise DeviceLostError(
            f"{self.name} keeps answering earlier requests; switch it off and on, then open "
            "the bench again"
        )

    def query(self, message: bytes) -> bytes:
        self.write(message)
        return self.read()

    def close(self) -> None:
        if self._release is not None:
            self._release()


def bulk_endpoints(device: Any) -> tuple[int, int, int]:
    """(interface number, bulk-out, bulk-in endpoint address) of the device's USBTMC interface."""
    for interface in device.get_active_configuration():
        if (interface.bInterfaceClass, interface.bInterfaceSubClass) != (
            USBTMC_CLASS,
            USBTMC_SUBCLASS,
        ):
            continue
        bulk = [e.bEndpointAddress for e in interface if e.bmAttributes & 0x03 == BULK]
        out = [a for a in bulk if not a & 0x80]
        into = [a for a in bulk if a & 0x80]
        if out and into:
            return interface.bInterfaceNumber, out[0], into[0]
    raise DeviceNotFoundError(
        f"USB device {device.idVendor:04x}:{device.idProduct:04x} has no USBTMC interface; "
        "is it the instrument the profile names?"
    )


def open_link(device: Any, name: str, timeout_s: float, fix_access: str) -> UsbTmcLink:
    """Configure a pyusb device, take its USBTMC interface from the kernel's usbtmc driver and
    return the link; `fix_access` tells the user how to get permission when it is refused."""
    try:
        try:
            device.get_active_configuration()
        except usb.core.USBError:  # not configured yet
            device.set_configuration()
        number, out, into = bulk_endpoints(device)
        try:
            if device.is_kernel_driver_active(number):
                device.detach_kernel_driver(number)
        except NotImplementedError:  # no kernel drivers to detach on this platform
            pass
    except usb.core.USBError as error:
        if error.errno == errno.EACCES:
            raise DeviceNotFoundError(f"{name}: no permission to open it; {fix_access}") from None
        raise DeviceNotFoundError(f"{name}: cannot open it ({error}); reconnect it") from None

    def release() -> None:
        import usb.util

        usb.util.dispose_resources(device)

    return UsbTmcLink(device, out, into, name, timeout_s, release)
