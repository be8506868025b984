"""Thorlabs APT motorised stage (K-Cube/T-Cube DC servo, e.g. KDC101 + Z825B or MTS50-Z8).

The controller is an FTDI serial link (115200 8N1, RTS/CTS). APT messages are a 6-byte header
(message id LE, then two parameter bytes or a data length LE, destination, source) and, when the
destination has bit 0x80 set, a data packet. Positions are encoder counts: mm x counts_per_mm.
While a move runs, wait() polls the DC status, answers each status update with the USB
"server alive" acknowledge (MOT_ACK_DCSTATUSUPDATE, at least once a second, or the controller
stops answering), and returns on the controller's own end-of-move message (MOVE_COMPLETED,
MOVE_HOMED or MOVE_STOPPED), checking the limit switches in the status it carries.
"""

from __future__ import annotations

import struct
import time
from typing import Literal, Protocol

from hardware.base import (
    DeviceLostError,
    DeviceNotFoundError,
    DeviceTimeoutError,
    HardwareError,
    SoftLimitError,
)
from hardware.checks import check_stage_target

HOST, USB_UNIT = 0x01, 0x50
CHANNEL_1 = 0x01

HW_RESPONSE = 0x0080  # the controller reports a fault (header only)
HW_RICHRESPONSE = 0x0081  # ... with a code and a text
MOD_SET_CHANENABLESTATE = 0x0210
MOT_MOVE_HOME = 0x0443
MOT_MOVE_HOMED = 0x0444
MOT_MOVE_RELATIVE = 0x0448
MOT_MOVE_ABSOLUTE = 0x0453
MOT_MOVE_COMPLETED = 0x0464
MOT_MOVE_STOP = 0x0465
MOT_MOVE_STOPPED = 0x0466
MOT_REQ_STATUSBITS = 0x0429
MOT_GET_STATUSBITS = 0x042A
MOT_REQ_DCSTATUSUPDATE = 0x0490
MOT_GET_DCSTATUSUPDATE = 0x0491
MOT_ACK_DCSTATUSUPDATE = 0x0492
END_OF_MOVE = (MOT_MOVE_COMPLETED, MOT_MOVE_HOMED, MOT_MOVE_STOPPED)

STOP_PROFILED = 0x02
# DC servo status bits
STATUS_FORWARD_LIMIT, STATUS_REVERSE_LIMIT = 0x00000001, 0x00000002
STATUS_MOVING = 0x00000010 | 0x00000020 | 0x00000040 | 0x00000080 | 0x00000200
STATUS_HOMED = 0x00000400
STATUS_ENABLED = 0x80000000

# encoder counts per mm of common actuators (Thorlabs APT documentation)
COUNTS_PER_MM = {
    "Z806": 34554.96,
    "Z812": 34554.96,
    "Z825": 34554.96,
    "Z812B": 34554.96,
    "Z825B": 34554.96,
    "MTS25-Z8": 34554.96,
    "MTS50-Z8": 34554.96,
    "PT1-Z8": 34554.96,
}


class Transport(Protocol):
    """What the driver needs of a serial port (pyserial's Serial has it)."""

    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int) -> bytes: ...

    @property
    def in_waiting(self) -> int:
        """Bytes received and not read yet."""

    def close(self) -> None: ...


def header(message_id: int, param1: int = 0, param2: int = 0, dest: int = USB_UNIT) -> bytes:
    """A header-only message."""
    return struct.pack("<HBBBB", message_id, param1, param2, dest, HOST)


def with_data(message_id: int, data: bytes, dest: int = USB_UNIT) -> bytes:
    """A message with a data packet (destination flagged with 0x80)."""
    return struct.pack("<HHBB", message_id, len(data), dest | 0x80, HOST) + data


def move_absolute(counts: int) -> bytes:
    return with_data(MOT_MOVE_ABSOLUTE, struct.pack("<Hl", CHANNEL_1, counts))


def move_relative(counts: int) -> bytes:
    return with_data(MOT_MOVE_RELATIVE, struct.pack("<Hl", CHANNEL_1, counts))


class AptController:
    """Message framing over a transport; unsolicited end-of-move messages are remembered."""

    def __init__(self, transport: Transport, name: str) -> None:
        self._transport, self.name = transport, name
        # (message id, data) of each end-of-move message received and not handled yet
        self.completions: list[tuple[int, bytes]] = []

    def send(self, message: bytes) -> None:
        try:
            self._transport.write(message)
        except OSError as error:
            raise DeviceLostError(
                f"APT controller '{self.name}': write failed ({error})"
            ) from error

    def _read_exact(self, size: int) -> bytes:
        try:
            data = self._transport.read(size)
        except OSError as error:
            raise DeviceLostError(f"APT controller '{self.name}': read failed ({error})") from error
        if len(data) != size:
            raise DeviceLostError(
                f"APT controller '{self.name}' stopped answering (got {len(data)} of {size} "
                "bytes); check its USB cable and power, then reconnect"
            )
        return data

    def receive(self) -> tuple[int, bytes]:
        """(message id, data packet or the two parameter bytes) of the next message."""
        raw = self._read_exact(6)
        message_id, length, dest, _source = struct.unpack("<HHBB", raw)
        if dest & 0x80:
            return message_id, self._read_exact(length)
        return message_id, raw[2:4]

    def _note(self, message_id: int, data: bytes) -> None:
        """Remember an end-of-move message; raise on a fault report; skip anything else."""
        if message_id in (HW_RESPONSE, HW_RICHRESPONSE):
            raise HardwareError(
                f"APT controller '{self.name}' reports a fault: {_fault_text(data)}; check "
                "the actuator cable and the stage's travel, then home it"
            )
        if message_id in END_OF_MOVE:
            self.completions.append((message_id, data))

    def request(self, message: bytes, reply_id: int) -> bytes:
        """Send and return the data of the reply reply_id, noting completions that arrive first."""
        self.send(message)
        for _ in range(16):
            message_id, data = self.receive()
            if message_id == reply_id:
                return data
            self._note(message_id, data)
        raise DeviceLostError(
            f"APT controller '{self.name}' never answered message 0x{reply_id:04x}; reconnect it"
        )

    def read_pending(self) -> None:
        """Read every message that has already arrived (unsolicited ones), without blocking."""
        try:
            while self._transport.in_waiting >= 6:
                self._note(*self.receive())
        except OSError as error:
            raise DeviceLostError(f"APT controller '{self.name}': read failed ({error})") from error

    def close(self) -> None:
        self._transport.close()


def _dc_status(data: bytes) -> tuple[int, int]:
    """(position counts, status bits) of a DC servo status packet (channel, position, velocity,
    motor current, status bits: 14 bytes, as GET_DCSTATUSUPDATE and MOVE_COMPLETED carry)."""
    _chan, position, _velocity, _current, bits = struct.unpack("<HlHhL", data)
    return position, bits


def _fault_text(data: bytes) -> str:
    if len(data) < 4:
        return "no details"
    _message, code = struct.unpack("<HH", data[:4])
    notes = data[4:].split(b"\0", 1)[0].decode("ascii", "replace").strip()
    return f"code {code}" + (f" ({notes})" if notes else "")


class AptStage:
    """A single-channel DC servo stage on an APT controller, in mm on the rail's axis."""

    kind: Literal["motorised", "manual"] = "motorised"

    def __init__(
        self,
        transport: Transport,
        name: str,
        limits_mm: tuple[float, float],
        counts_per_mm: float,
        poll_interval_s: float = 0.05,
    ) -> None:
        self.name, self.limits_mm, self.counts_per_mm = name, limits_mm, counts_per_mm
        self._apt = AptController(transport, name)
        self._poll = poll_interval_s
        self._apt.send(header(MOD_SET_CHANENABLESTATE, CHANNEL_1, 0x01))

    def _status(self) -> tuple[int, int]:
        """(position counts, status bits) from a DC status update."""
        data = self._apt.request(header(MOT_REQ_DCSTATUSUPDATE, CHANNEL_1), MOT_GET_DCSTATUSUPDATE)
        return _dc_status(data)

    @property
    def position_mm(self) -> float:
        return self._status()[0] / self.counts_per_mm

    @property
    def is_moving(self) -> bool:
        return bool(self._status()[1] & STATUS_MOVING)

    def status_bits(self) -> int:
        data = self._apt.request(header(MOT_REQ_STATUSBITS, CHANNEL_1), MOT_GET_STATUSBITS)
        return struct.unpack("<HL", data)[1]

    def _counts(self, mm: float) -> int:
        return round(mm * self.counts_per_mm)

    def _start(self, message: bytes) -> None:
        """Send a move; end-of-move messages of earlier moves no longer count."""
        self._apt.read_pending()
        self._apt.completions.clear()
        self._apt.send(message)

    def move_to(self, target_mm: float) -> None:
        target = check_stage_target(self.name, target_mm, self.limits_mm)
        self._start(move_absolute(self._counts(target)))

    def move_by(self, delta_mm: float) -> None:
        here = self.position_mm
        check_stage_target(self.name, here + delta_mm, self.limits_mm)
        self._start(move_relative(self._counts(delta_mm)))

    def home(self) -> None:
        self._start(header(MOT_MOVE_HOME, CHANNEL_1))

    def stop(self) -> None:
        self._apt.send(header(MOT_MOVE_STOP, CHANNEL_1, STOP_PROFILED))

    def wait(self, timeout_s: float | None = None) -> None:
        """Return on the controller's end-of-move message (or a status that shows no motion)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            self._apt.read_pending()
            if self._apt.completions:
                message_id, data = self._apt.completions.pop()
                self._apt.completions.clear()
                if message_id != MOT_MOVE_HOMED:  # MOVE_HOMED is a header without status
                    self._check_limit_switches(*_dc_status(data))
                return
            position, bits = self._status()
            if self._apt.completions:  # it arrived ahead of the status reply
                continue
            if not bits & STATUS_MOVING:
                self._check_limit_switches(position, bits)
                return
            self._apt.send(header(MOT_ACK_DCSTATUSUPDATE))  # USB "server alive"
            if deadline is not None and time.monotonic() > deadline:
                raise DeviceTimeoutError(
                    f"stage '{self.name}' still moving after {timeout_s:g} s; wait longer or stop"
                )
            time.sleep(self._poll)

    def _check_limit_switches(self, position: int, bits: int) -> None:
        if bits & (STATUS_FORWARD_LIMIT | STATUS_REVERSE_LIMIT):
            raise SoftLimitError(
                f"stage '{self.name}' stopped on a hardware limit switch at "
                f"{position / self.counts_per_mm:.4f} mm; check limits_mm in the profile"
            )

    def close(self) -> None:
        self._apt.close()


def open_apt_stage(
    serial_number: str,
    name: str,
    limits_mm: tuple[float, float],
    actuator: str | None = None,
    counts_per_mm: float | None = None,
) -> AptStage:
    """Find the controller's FTDI port by serial number and open it (115200 8N1, RTS/CTS)."""
    if counts_per_mm is None:
        if actuator not in COUNTS_PER_MM:
            raise HardwareError(
                f"stage '{name}': unknown actuator {actuator!r}; use one of "
                f"{', '.join(COUNTS_PER_MM)} or give counts_per_mm"
            )
        counts_per_mm = COUNTS_PER_MM[actuator]
    import serial
    from serial.tools import list_ports

    ports = list(list_ports.comports())
    match = [p for p in ports if p.serial_number == serial_number]
    if not match:
        seen = ", ".join(f"{p.device} (serial {p.serial_number})" for p in ports) or "none"
        raise DeviceNotFoundError(
            f"stage '{name}': no APT controller with serial number {serial_number} is connected "
            f"(serial ports seen: {seen}); plug it in and power it, or fix serial_number"
        )
    try:
        port = serial.Serial(match[0].device, 115200, timeout=1.0, rtscts=True)
        port.reset_input_buffer()
        port.reset_output_buffer()
        port.rts = True
    except serial.SerialException as error:
        raise DeviceNotFoundError(
            f"stage '{name}': cannot open {match[0].device}: {error}"
        ) from error
    return AptStage(port, name, limits_mm, counts_per_mm)
