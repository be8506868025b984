"""Fake transports that behave like the real devices, byte for byte."""

from __future__ import annotations

import struct

import cv2
import numpy as np

from hardware.drivers import apt_stage as apt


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
