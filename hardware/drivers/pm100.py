"""Thorlabs PM100-series optical power meter (PM100D, PM100A, PM100USB, PM16, PM400) over USBTMC.

The console speaks SCPI in USBTMC messages (hardware.drivers.usbtmc): "*IDN?" answers
"Thorlabs,PM100D,P0012345,2.7.0"; "SENS:CORR:WAV <nm>" corrects the sensor's responsivity for
the wavelength; "SENS:AVER:COUN <n>" averages n samples (about 0.3 ms each) per reading;
"CONF:POW" then "READ?" reads the power in watts ("MEAS:POW?" does both); zeroing is
"SENS:CORR:COLL:ZERO:INIT" and polling "SENS:CORR:COLL:ZERO:STAT?" until 0. After every
setting the driver reads "SYST:ERR?" (answers like '0,"No error"') until the queue is empty and
raises on the first error it holds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

from hardware.base import (
    DeviceNotFoundError,
    DeviceTimeoutError,
    HardwareError,
    RadiometerReading,
)
from hardware.checks import check_count, check_setting
from hardware.drivers.usb_discovery import PM100_PRODUCTS as PRODUCTS
from hardware.drivers.usb_discovery import THORLABS_VENDOR as VENDOR_ID
from hardware.drivers.usb_discovery import serial_number as read_serial
from hardware.drivers.usbtmc import UsbTmcLink, open_link

OVER_RANGE = 9.9e37  # SCPI's NaN (9.91E+37): no sensor, or the light beyond the range
MAX_AVERAGES = 10000
MAX_ERRORS = 16  # entries read from the error queue at most
ACCESS_FIX = (
    "run packaging/install-linux.sh (udev rules for the Thorlabs vendor id 1313, group "
    "plugdev), then log out and in"
)


class PM100:
    """A PM100-series console and its sensor, behind an aperture of `aperture_mm` at the pupil."""

    def __init__(
        self,
        link: UsbTmcLink,
        name: str,
        aperture_mm: float,
        wavelength_nm: float,
        averages: int = 100,
        clock: Callable[[], float] = time.time,
        poll_s: float = 0.1,
    ) -> None:
        self._link, self.name, self.aperture_mm = link, name, aperture_mm
        self._clock, self._poll = clock, poll_s
        self._closed = False
        idn = self._query("*IDN?").split(",")
        if len(idn) < 4 or idn[0].strip().lower() != "thorlabs":
            raise DeviceNotFoundError(
                f"power meter '{name}' answers *IDN? with {','.join(idn)!r}, not a Thorlabs "
                "console; check which USB device the profile names"
            )
        self.model, self.serial_number, self.firmware = (f.strip() for f in idn[1:4])
        self._command("*CLS")
        self.sensor = self._query("SYST:SENS:IDN?").split(",")[0].strip()
        self._command("SENS:POW:UNIT W")
        self._command("SENS:POW:RANG:AUTO ON")
        self._command("CONF:POW")
        self._check_errors("configuring power readings")
        self._wavelength = math.nan
        self.set_wavelength(wavelength_nm)
        self.set_averages(averages)
        self.zero_w = 0.0

    # SCPI ------------------------------------------------------------------------------------
    def _command(self, text: str) -> None:
        if self._closed:
            raise HardwareError(f"power meter '{self.name}' is closed; open the bench again")
        self._link.write(text.encode("ascii") + b"\n")

    def _query(self, text: str) -> str:
        self._command(text)
        return self._link.read().decode("ascii", "replace").strip()

    def _number(self, text: str) -> float:
        reply = self._query(text)
        try:
            return float(reply)
        except ValueError:
            raise HardwareError(
                f"power meter '{self.name}' answered {reply!r} to {text}, not a number; "
                "check its firmware, then switch it off and on"
            ) from None

    def _check_errors(self, doing: str) -> None:
        """Empty the error queue; raise on the first error it held."""
        errors = []
        for _ in range(MAX_ERRORS):
            reply = self._query("SYST:ERR?")
            code = reply.split(",", 1)[0].strip()
            if code in ("0", "+0"):
                break
            errors.append(reply)
        if errors:
            raise HardwareError(
                f"power meter '{self.name}' refused {doing}: {'; '.join(errors)}; check the "
                "sensor and the setting in the profile's [radiometer]"
            )

    # Radiometer protocol ---------------------------------------------------------------------
    @property
    def wavelength_nm(self) -> float:
        return self._wavelength

    def set_wavelength(self, wavelength_nm: float) -> None:
        low = self._number("SENS:CORR:WAV? MIN")
        high = self._number("SENS:CORR:WAV? MAX")
        device = f"power meter '{self.name}' ({self.sensor})"
        nm = check_setting(device, "wavelength_nm", wavelength_nm, (low, high))
        self._command(f"SENS:CORR:WAV {nm:g}")
        self._check_errors(f"the wavelength {nm:g} nm")
        self._wavelength = self._number("SENS:CORR:WAV?")

    def set_averages(self, count: int) -> None:
        check_count(f"power meter '{self.name}'", "averages", count, (1, MAX_AVERAGES))
        self._command(f"SENS:AVER:COUN {count}")
        self._check_errors(f"averaging {count} samples")
        self.averages = count

    def read(self) -> RadiometerReading:
        watts = self._number("READ?")
        if not math.isfinite(watts) or abs(watts) >= OVER_RANGE:
            self._check_errors("a power reading")
            raise HardwareError(
                f"power meter '{self.name}' reads out of range ({watts:g}); check that the "
                "sensor is plugged in and the light is within its range"
            )
        return RadiometerReading(watts, self.aperture_mm, self._wavelength, self._clock())

    def zero(self, timeout_s: float = 30.0) -> None:
        self._command("SENS:CORR:COLL:ZERO:INIT")
        deadline = time.monotonic() + timeout_s
        while self._query("SENS:CORR:COLL:ZERO:STAT?") not in ("0", "+0"):
            if time.monotonic() > deadline:
                raise DeviceTimeoutError(
                    f"power meter '{self.name}' still zeroing after {timeout_s:g} s; "
                    "switch it off and on, then zero again"
                )
            time.sleep(self._poll)
        self._check_errors("zeroing")
        self.zero_w = self._number("SENS:CORR:COLL:ZERO:MAGN?")

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._link.close()


def _find_meters() -> Iterable[Any]:
    import usb.core

    try:
        return list(usb.core.find(find_all=True, idVendor=VENDOR_ID))
    except usb.core.NoBackendError:
        raise DeviceNotFoundError(
            "pyusb finds no libusb, so the power meter cannot be opened; install libusb "
            "(Debian/Ubuntu: sudo apt-get install libusb-1.0-0)"
        ) from None


def open_pm100(
    name: str,
    serial_number: str | None,
    aperture_mm: float,
    wavelength_nm: float,
    averages: int = 100,
    timeout_s: float = 3.0,
    find: Callable[[], Iterable[Any]] | None = None,
) -> PM100:
    """Open the PM100-series console with this serial number (the only one when None);
    `find` lists the USB devices (pyusb's, of the Thorlabs vendor id, by default)."""
    found = (find or _find_meters)()
    meters = [d for d in found if d.idVendor == VENDOR_ID and d.idProduct in PRODUCTS]
    serials = [read_serial(d) for d in meters]
    seen = (
        ", ".join(
            f"{PRODUCTS[d.idProduct]} (serial {s or 'unreadable'})"
            for d, s in zip(meters, serials, strict=True)
        )
        or "none"
    )
    if serial_number is not None:
        meters = [d for d, s in zip(meters, serials, strict=True) if s == serial_number]
    if len(meters) != 1:
        what = f"with serial number {serial_number} " if serial_number is not None else ""
        fix = (
            "give serial_number in [radiometer] to pick one"
            if len(meters) > 1
            else "plug it in and switch it on, or fix serial_number in [radiometer]"
        )
        if serial_number is not None and None in serials:
            fix += f"; some serial numbers could not be read: {ACCESS_FIX}"
        count = "several" if len(meters) > 1 else "no"
        raise DeviceNotFoundError(
            f"power meter '{name}': {count} Thorlabs PM100-series console {what}is connected "
            f"(seen: {seen}); {fix}"
        )
    link = open_link(meters[0], f"power meter '{name}'", timeout_s, ACCESS_FIX)
    try:
        return PM100(link, name, aperture_mm, wavelength_nm, averages)
    except BaseException:
        link.close()
        raise
