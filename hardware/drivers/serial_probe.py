"""A serial temperature probe with a line protocol: "T?\\n" -> "23.45\\n" (degrees Celsius)."""

from __future__ import annotations

import time
from typing import Protocol

from hardware.base import DeviceLostError, DeviceNotFoundError, HardwareError, TemperatureReading

QUERY = b"T?\n"


class LineTransport(Protocol):
    def write(self, data: bytes) -> int | None: ...

    def readline(self) -> bytes: ...

    def close(self) -> None: ...


class SerialProbe:
    def __init__(self, transport: LineTransport, name: str) -> None:
        self._transport, self.name = transport, name

    def read(self) -> TemperatureReading:
        try:
            self._transport.write(QUERY)
            line = self._transport.readline()
        except OSError as error:
            raise DeviceLostError(f"probe '{self.name}': serial link failed ({error})") from error
        if not line.endswith(b"\n"):
            raise DeviceLostError(
                f"probe '{self.name}' did not answer in time (got {line!r}); check the cable"
            )
        try:
            celsius = float(line.decode("ascii").strip())
        except (UnicodeDecodeError, ValueError) as error:
            raise HardwareError(
                f"probe '{self.name}' answered {line!r}, not a temperature; check baud rate and "
                "that the device speaks the 'T?' protocol"
            ) from error
        return TemperatureReading(celsius, time.time())

    def close(self) -> None:
        self._transport.close()


def open_serial_probe(port: str, name: str, baud: int = 9600) -> SerialProbe:
    import serial

    try:
        link = serial.Serial(port, baud, timeout=1.0)
    except serial.SerialException as error:
        raise DeviceNotFoundError(
            f"probe '{name}': cannot open serial port {port} ({error}); plug the probe in or fix "
            "port in the bench profile"
        ) from error
    return SerialProbe(link, name)
