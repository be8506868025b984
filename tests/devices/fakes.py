"""Fake transports that behave like the real devices, byte for byte."""

from __future__ import annotations

import errno
import struct
from dataclasses import dataclass, field

import cv2
import numpy as np
import usb.core

from hardware.drivers import apt_stage as apt
from hardware.drivers import usbtmc


class FakeAptController:
    """A KDC101 on the other end of the serial link: parses every message and replies like it.

    Moves take `steps_per_move` status polls or "server alive" acknowledges (the time the host
    spends between them); the controller then sends MOVE_COMPLETED (or MOVE_HOMED) unsolicited,
    and MOVE_STOPPED after a stop (none of them when `sends_completions` is False).
    `switches` holds the limit-switch bits the stage is on.
    `written` keeps every message the driver sent, for byte checks.
    """

    def __init__(self, position_counts: int = 0, steps_per_move: int = 3) -> None:
        self.position = position_counts
        self.target = position_counts
        self.steps_per_move = steps_per_move
        self.remaining = 0
        self.homing = False
        self.enabled = False
        self.switches = 0
        self.sends_completions = True
        self.written: list[bytes] = []
        self._buffer = b""
        self._out = b""
        self.unplugged = False

    # transport side -------------------------------------------------------------------------
    def write(self, data: bytes) -> int:
        if self.unplugged:
            raise OSError("device disconnected")
        self._buffer += data
        while len(self._buffer) >= 6:
            message_id, length, dest, source = struct.unpack("<HHBB", self._buffer[:6])
            size = 6 + (length if dest & 0x80 else 0)
            if len(self._buffer) < size:
                break
            message, self._buffer = self._buffer[:size], self._buffer[size:]
            self.written.append(message)
            assert source == apt.HOST and dest & 0x7F == apt.USB_UNIT, message.hex()
            self._handle(message_id, message)
        return len(data)

    def read(self, size: int) -> bytes:
        if self.unplugged:
            return b""
        data, self._out = self._out[:size], self._out[size:]
        return data

    @property
    def in_waiting(self) -> int:
        return 0 if self.unplugged else len(self._out)

    def close(self) -> None:
        pass

    # controller side ------------------------------------------------------------------------
    def _reply(self, message_id: int, data: bytes) -> None:
        self._out += struct.pack("<HHBB", message_id, len(data), apt.HOST | 0x80, apt.USB_UNIT)
        self._out += data

    def _start(self, target: int, homing: bool = False) -> None:
        self.target, self.homing, self.remaining = target, homing, self.steps_per_move

    def _handle(self, message_id: int, message: bytes) -> None:
        if message_id == apt.MOD_SET_CHANENABLESTATE:
            self.enabled = message[3] == 0x01
        elif message_id == apt.MOT_MOVE_ABSOLUTE:
            self._start(struct.unpack("<Hl", message[6:])[1])
        elif message_id == apt.MOT_MOVE_RELATIVE:
            self._start(self.target + struct.unpack("<Hl", message[6:])[1])
        elif message_id == apt.MOT_MOVE_HOME:
            self._start(0, homing=True)
        elif message_id == apt.MOT_MOVE_STOP:
            self.target, self.remaining = self.position, 0
            if self.sends_completions:
                self._reply(apt.MOT_MOVE_STOPPED, self._status_data())
        elif message_id == apt.MOT_ACK_DCSTATUSUPDATE:
            self._advance()
        elif message_id == apt.MOT_REQ_DCSTATUSUPDATE:
            self._advance()
            self._reply(apt.MOT_GET_DCSTATUSUPDATE, self._status_data())
        elif message_id == apt.MOT_REQ_STATUSBITS:
            self._reply(apt.MOT_GET_STATUSBITS, struct.pack("<HL", 1, self._bits()))
        else:
            raise AssertionError(f"unexpected APT message {message.hex()}")

    def _bits(self) -> int:
        bits = apt.STATUS_ENABLED if self.enabled else 0
        if self.remaining:
            bits |= 0x200 if self.homing else (0x10 if self.target > self.position else 0x20)
        return bits | apt.STATUS_HOMED | self.switches

    def _status_data(self) -> bytes:
        return struct.pack("<HlHhL", 1, self.position, 0, 0, self._bits())

    def _advance(self) -> None:
        if not self.remaining:
            return
        self.remaining -= 1
        self.position += (self.target - self.position) // (self.remaining + 1)
        if not self.remaining:
            self.position = self.target
            if not self.sends_completions:
                return
            done = apt.MOT_MOVE_HOMED if self.homing else apt.MOT_MOVE_COMPLETED
            if done == apt.MOT_MOVE_HOMED:  # header-only message
                self._out += struct.pack("<HBBBB", done, 1, 0, apt.HOST, apt.USB_UNIT)
            else:
                self._reply(done, self._status_data())


class FakeCapture:
    """cv2.VideoCapture look-alike: a UVC camera delivering BGR8 or raw 16-bit frames."""

    SUPPORTED = {
        cv2.CAP_PROP_FRAME_WIDTH,
        cv2.CAP_PROP_FRAME_HEIGHT,
        cv2.CAP_PROP_CONVERT_RGB,
        cv2.CAP_PROP_FOURCC,
        cv2.CAP_PROP_AUTO_EXPOSURE,
        cv2.CAP_PROP_EXPOSURE,
        cv2.CAP_PROP_GAIN,
    }

    def __init__(self, width: int, height: int, raw16: bool = False, opened: bool = True) -> None:
        self.width, self.height, self.raw16, self.opened = width, height, raw16, opened
        self.props = {cv2.CAP_PROP_EXPOSURE: 100.0, cv2.CAP_PROP_GAIN: 0.0}
        self.unplugged = False
        self.released = False
        self.reads = 0

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, prop: int, value: float) -> bool:
        if prop not in self.SUPPORTED:
            return False
        self.props[prop] = value
        return True

    def get(self, prop: int) -> float:
        return float(self.props.get(prop, 0.0))

    def read(self):
        if self.unplugged:
            return False, None
        self.reads += 1
        level = self.props[cv2.CAP_PROP_EXPOSURE]
        if self.raw16 and self.props.get(cv2.CAP_PROP_CONVERT_RGB) == 0:
            return True, np.full((self.height, self.width), int(level) * 10, np.uint16)
        return True, np.full((self.height, self.width, 3), min(255, int(level)), np.uint8)

    def release(self) -> None:
        self.released = True


class FakeSerialLine:
    """A serial probe: answers "T?\\n" with the temperature line, or nothing once unplugged."""

    def __init__(self, replies: list[bytes]) -> None:
        self.replies = list(replies)
        self.written: list[bytes] = []
        self.unplugged = False

    def write(self, data: bytes) -> int:
        self.written.append(data)
        return len(data)

    def readline(self) -> bytes:
        if self.unplugged or not self.replies:
            return b""  # a timeout
        return self.replies.pop(0) if len(self.replies) > 1 else self.replies[0]

    def close(self) -> None:
        pass


@dataclass
class FakeEndpoint:
    bEndpointAddress: int  # noqa: N815 - pyusb's names
    bmAttributes: int = 0x02  # noqa: N815


@dataclass
class FakeInterface:
    bInterfaceNumber: int  # noqa: N815
    bInterfaceClass: int  # noqa: N815
    bInterfaceSubClass: int  # noqa: N815
    endpoints: list = field(default_factory=list)

    def __iter__(self):
        return iter(self.endpoints)


class FakeUsbContext:
    """pyusb's per-device resource holder: usb.util.dispose_resources(device) calls dispose."""

    def dispose(self, device) -> None:
        device.disposed = True


class FakePM100:
    """A PM100D console with an S120C sensor on the other end of USB, as pyusb shows it.

    Bulk-out transfers are parsed as USBTMC messages (the header's bTag, its inverse, reserved
    zeros, TransferSize, EOM and the padding to 4 bytes are all checked) and their SCPI run;
    REQUEST_DEV_DEP_MSG_IN is answered on bulk-in with at most `reply_limit` bytes of the reply
    per transfer (EOM on the last). `power_w` is the light on the sensor; `unplugged` makes every
    transfer fail as a vanished device does (ENODEV), `silent` makes reads time out.
    `commands` keeps every SCPI line received, `transfers` every bulk-out transfer.
    """

    OUT, IN = 0x02, 0x81
    WAVELENGTH_NM = (400.0, 1100.0)  # the S120C's range

    def __init__(self, serial_number: str = "P0012345", product_id: int = 0x8078) -> None:
        self.idVendor, self.idProduct = 0x1313, product_id  # noqa: N815
        self.serial_number, self.iSerialNumber = serial_number, 3  # noqa: N815
        self.interfaces = [
            FakeInterface(0, 0xFE, 0x01),  # DFU-like interface without bulk endpoints
            FakeInterface(
                1, usbtmc.USBTMC_CLASS, usbtmc.USBTMC_SUBCLASS,
                [FakeEndpoint(0x83, 0x03), FakeEndpoint(self.OUT), FakeEndpoint(self.IN)],
            ),
        ]  # fmt: skip
        self.kernel_driver = True  # Linux's usbtmc module holds the interface
        self._ctx, self.disposed = FakeUsbContext(), False
        self.power_w = 1.5e-6
        self.dark_w = 2.0e-9  # what the sensor reads with no light
        self.wavelength_nm, self.averages, self.zero_w = 633.0, 1, 0.0
        self.zeroing_polls = 2
        self.reply_limit = 4096
        self.unplugged = self.silent = False
        self.errors: list[str] = []
        self.commands: list[str] = []
        self.transfers: list[bytes] = []
        self._zeroing = 0
        self._output = b""
        self._replies: list[bytes] = []  # bulk-in transfers ready to be read

    # pyusb side ------------------------------------------------------------------------------
    def get_active_configuration(self):
        return self.interfaces

    def is_kernel_driver_active(self, number: int) -> bool:
        return self.kernel_driver and number == 1

    def detach_kernel_driver(self, number: int) -> None:
        self.kernel_driver = False

    def _check_present(self) -> None:
        if self.unplugged:
            raise usb.core.USBError("No such device (it may have been disconnected)", errno.ENODEV)

    def write(self, endpoint: int, data: bytes, timeout: int | None = None) -> int:
        self._check_present()
        assert endpoint == self.OUT and not self.kernel_driver
        data = bytes(data)
        self.transfers.append(data)
        assert len(data) % 4 == 0, f"transfer not padded to 4 bytes: {data.hex()}"
        msg_id, tag, inverse, zero, size, attributes = struct.unpack_from("<BBBBIB", data)
        assert 1 <= tag <= 255 and inverse == ~tag & 0xFF and zero == 0, data[:12].hex()
        if msg_id == usbtmc.DEV_DEP_MSG_OUT:
            assert attributes == usbtmc.EOM and data[9:12] == bytes(3), data[:12].hex()
            message = data[12 : 12 + size]
            assert data[12 + size :] == bytes(len(data) - 12 - size), "padding is not zeros"
            for line in message.decode("ascii").strip().split("\n"):
                self.commands.append(line)
                self._run(line.strip())
        elif msg_id == usbtmc.REQUEST_DEV_DEP_MSG_IN:
            assert len(data) == 12 and attributes == 0, data.hex()
            part = self._output[: min(size, self.reply_limit)]
            self._output = self._output[len(part) :]
            eom = usbtmc.EOM if not self._output else 0
            head = (usbtmc.DEV_DEP_MSG_IN, tag, ~tag & 0xFF, len(part), eom)
            reply = struct.pack("<BBBxIB3x", *head)
            self._replies.append(reply + part + bytes(-len(part) % 4))
        else:
            raise AssertionError(f"unexpected USBTMC message {data[:12].hex()}")
        return len(data)

    def read(self, endpoint: int, size: int, timeout: int | None = None):
        self._check_present()
        assert endpoint == self.IN
        if self.silent or not self._replies:
            raise usb.core.USBTimeoutError("Operation timed out", errno.ETIMEDOUT)
        reply = self._replies.pop(0)
        return bytearray(reply[:size])

    # instrument side -------------------------------------------------------------------------
    def _answer(self, text: str) -> None:
        self._output += text.encode("ascii") + b"\n"

    def _run(self, line: str) -> None:
        command, _, argument = line.partition(" ")
        low, high = self.WAVELENGTH_NM
        if command == "*IDN?":
            self._answer(f"Thorlabs,PM100D,{self.serial_number},2.7.0")
        elif command in ("*CLS", "SENS:POW:UNIT", "SENS:POW:RANG:AUTO", "CONF:POW"):
            pass
        elif command == "SYST:SENS:IDN?":
            self._answer("S120C,1234567,15-Mar-2024,1,18,289")
        elif command == "SYST:ERR?":
            self._answer(self.errors.pop(0) if self.errors else '0,"No error"')
        elif command == "SENS:CORR:WAV?":
            value = {"MIN": low, "MAX": high}.get(argument, self.wavelength_nm)
            self._answer(f"{value:.6E}")
        elif command == "SENS:CORR:WAV":
            nm = float(argument)
            if low <= nm <= high:
                self.wavelength_nm = nm
            else:
                self.errors.append('-222,"Data out of range"')
        elif command == "SENS:AVER:COUN":
            self.averages = int(argument)
        elif command in ("READ?", "MEAS:POW?"):
            self._answer(f"{self.power_w + self.dark_w - self.zero_w:.9E}")
        elif command == "SENS:CORR:COLL:ZERO:INIT":
            self._zeroing = self.zeroing_polls
        elif command == "SENS:CORR:COLL:ZERO:STAT?":
            self._answer("1" if self._zeroing else "0")
            if self._zeroing:
                self._zeroing -= 1
                if not self._zeroing:
                    self.zero_w = self.power_w + self.dark_w
        elif command == "SENS:CORR:COLL:ZERO:MAGN?":
            self._answer(f"{self.zero_w:.9E}")
        else:
            self.errors.append(f'-113,"Undefined header;{line}"')
