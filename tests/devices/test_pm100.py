"""The PM100 driver speaks SCPI in USBTMC messages byte for byte, checked against a fake console."""

import struct

import pytest

from hardware.base import (
    DeviceLostError,
    DeviceNotFoundError,
    DeviceTimeoutError,
    HardwareError,
    ProfileError,
    Radiometer,
    SettingError,
)
from hardware.config import resource_file
from hardware.drivers import pm100, usbtmc
from hardware.drivers.pm100 import PM100, open_pm100
from hardware.profile import load_bench, parse_profile

from .fakes import FakePM100

SIM = resource_file("benches", "sim").read_text()


def new_meter(**settings):
    fake = FakePM100()
    fake.kernel_driver = False
    link = usbtmc.UsbTmcLink(fake, fake.OUT, fake.IN, "power meter 'pm'", timeout_s=0.1)
    options = {"aperture_mm": 8.0, "wavelength_nm": 550.0, "averages": 100} | settings
    return PM100(link, "pm", poll_s=0.0, **options), fake


def test_usbtmc_framing_bytes():
    # DEV_DEP_MSG_OUT, bTag 1 and its inverse, size 6, EOM, then the command and 2 pad bytes
    assert usbtmc.dev_dep_msg_out(1, b"*IDN?\n") == bytes.fromhex(
        "0101fe00 06000000 01000000 2a49444e3f0a 0000".replace(" ", "")
    )
    # REQUEST_DEV_DEP_MSG_IN, bTag 2, at most 4096 bytes, no TermChar
    assert usbtmc.request_dev_dep_msg_in(2, 4096) == bytes.fromhex("0202fd000010000000000000")
    assert len(usbtmc.dev_dep_msg_out(200, b"READ?\n\n")) % 4 == 0  # 12 + 7 -> 20


def test_opening_identifies_and_configures_the_console():
    meter, fake = new_meter()
    assert (meter.model, meter.serial_number, meter.firmware) == ("PM100D", "P0012345", "2.7.0")
    assert meter.sensor == "S120C" and isinstance(meter, Radiometer)
    assert fake.commands == [
        "*IDN?", "*CLS", "SYST:SENS:IDN?", "SENS:POW:UNIT W", "SENS:POW:RANG:AUTO ON",
        "CONF:POW", "SYST:ERR?", "SENS:CORR:WAV? MIN", "SENS:CORR:WAV? MAX",
        "SENS:CORR:WAV 550", "SYST:ERR?", "SENS:CORR:WAV?", "SENS:AVER:COUN 100", "SYST:ERR?",
    ]  # fmt: skip
    assert fake.wavelength_nm == meter.wavelength_nm == 550.0 and fake.averages == 100
    # the first transfer is *IDN? as bTag 1, then its reply request as bTag 2
    assert fake.transfers[0] == usbtmc.dev_dep_msg_out(1, b"*IDN?\n")
    assert fake.transfers[1] == bytes.fromhex("0202fd000010000000000000")


def test_a_reading_is_the_power_in_watts():
    meter, fake = new_meter()
    fake.power_w, fake.dark_w = 2.5e-6, 0.0
    reading = meter.read()
    assert fake.commands[-1] == "READ?"
    assert reading.watts == pytest.approx(2.5e-6, rel=1e-9)
    assert (reading.aperture_mm, reading.wavelength_nm) == (8.0, 550.0)
    assert reading.irradiance_w_m2 == pytest.approx(2.5e-6 / (3.141592653589793 * 0.004**2))


def test_a_reply_in_several_transfers_is_joined_until_eom():
    meter, fake = new_meter()
    fake.reply_limit = 5  # "Thorlabs,PM100D,..." arrives 5 bytes at a time
    sent = len(fake.transfers)
    meter._link.write(b"*IDN?\n")
    assert meter._link.read() == b"Thorlabs,PM100D,P0012345,2.7.0\n"
    requests = fake.transfers[sent + 1 :]
    assert len(requests) == 7 and all(r[0] == usbtmc.REQUEST_DEV_DEP_MSG_IN for r in requests)


def test_btag_runs_1_to_255_and_skips_0():
    meter, fake = new_meter()
    meter._link._tag = 254
    meter.read()
    tags = [t[1] for t in fake.transfers[-2:]]
    assert tags == [255, 1]  # READ?, then the request for its reply, wrapping past 0


def test_wavelength_outside_the_sensor_is_refused_before_it_is_sent():
    meter, fake = new_meter()
    with pytest.raises(SettingError, match=r"wavelength_nm 1550 is outside .*\[400, 1100\]"):
        meter.set_wavelength(1550.0)
    assert "SENS:CORR:WAV 1550" not in fake.commands and meter.wavelength_nm == 550.0
    meter.set_wavelength(633.0)
    assert fake.wavelength_nm == meter.wavelength_nm == 633.0


def test_errors_in_the_queue_are_raised_with_their_text():
    meter, fake = new_meter()
    fake.errors = ['-222,"Data out of range"', '-113,"Undefined header"']
    with pytest.raises(HardwareError, match=r'refused averaging 5 samples: -222,"Data out of'):
        meter.set_averages(5)
    assert fake.commands[-3:] == ["SYST:ERR?"] * 3  # read until the queue is empty
    with pytest.raises(SettingError, match="averages must be a whole number"):
        meter.set_averages(0)


def test_zeroing_waits_for_the_console_and_reads_the_offset():
    meter, fake = new_meter()
    fake.power_w, fake.dark_w = 0.0, 3e-9  # the light blocked
    meter.zero()
    assert fake.commands.count("SENS:CORR:COLL:ZERO:STAT?") == 3  # busy, busy, done
    assert meter.zero_w == pytest.approx(3e-9)
    fake.power_w = 1e-6
    assert meter.read().watts == pytest.approx(1e-6, rel=1e-6)


def test_zeroing_that_never_ends_times_out():
    meter, fake = new_meter()
    fake.zeroing_polls = 10**9
    with pytest.raises(DeviceTimeoutError, match="still zeroing"):
        meter.zero(timeout_s=0.01)


def test_over_range_is_an_error_not_a_number():
    meter, fake = new_meter()
    fake.power_w, fake.dark_w = 9.91e37, 0.0  # SCPI's NaN: no sensor head
    with pytest.raises(HardwareError, match="out of range"):
        meter.read()


def test_a_meter_that_disappears_or_stops_answering():
    meter, fake = new_meter()
    fake.silent = True
    with pytest.raises(DeviceTimeoutError, match=r"did not answer within 0\.1 s.*timeout_s"):
        meter.read()
    fake.silent = False  # the late reply to the timed-out request is skipped by its bTag
    fake.power_w, fake.dark_w = 4e-7, 0.0
    assert meter.read().watts == pytest.approx(4e-7)
    fake.unplugged = True
    with pytest.raises(DeviceLostError, match="went away.*reconnect"):
        meter.read()


def test_a_malformed_header_is_a_lost_device():
    meter, fake = new_meter()
    fake.read = lambda endpoint, size, timeout=None: struct.pack("<BBBxIB3x", 2, 9, 9, 0, 1)
    with pytest.raises(DeviceLostError, match="malformed USBTMC header"):
        meter.read()


def test_a_reply_that_never_ends_or_falls_short_is_a_lost_device():
    meter, fake = new_meter()
    meter._link.write(b"*IDN?\n")
    fake._output = b"x" * (usbtmc.MAX_REPLY + 8192)
    with pytest.raises(DeviceLostError, match="without ending its reply"):
        meter._link.read()
    short = struct.pack("<BBBxIB3x", 2, 1, 0xFE, 40, 1) + b"0.5\n"  # announces 40 bytes
    replies = iter([short, b""])
    fake.read = lambda endpoint, size, timeout=None: next(replies)
    meter._link._tag = 0
    with pytest.raises(DeviceLostError, match="announced 40 bytes and sent 4"):
        meter._link.read()


def test_open_finds_the_console_by_serial_number_and_detaches_the_kernel_driver():
    first, second = FakePM100("P0000001"), FakePM100("P0000002", product_id=0x8072)
    other = FakePM100("X")
    other.idProduct = 0x8089  # a Thorlabs camera, not a power meter
    meter = open_pm100("pm", "P0000002", 8.0, 550.0, find=lambda: [first, other, second])
    assert meter.serial_number == "P0000002" and not second.kernel_driver
    assert first.commands == [] and first.kernel_driver
    with pytest.raises(DeviceNotFoundError, match=r"several .* give serial_number"):
        open_pm100("pm", None, 8.0, 550.0, find=lambda: [first, second])
    with pytest.raises(DeviceNotFoundError, match=r"no .*P0000009.*seen: PM100D \(serial P0000001"):
        open_pm100("pm", "P0000009", 8.0, 550.0, find=lambda: [first])


def test_the_pm100_product_ids():
    assert pm100.VENDOR_ID == 0x1313
    assert {pm100.PRODUCTS[p] for p in (0x8078, 0x8079, 0x8072, 0x8075, 0x807B)} == {
        "PM100D", "PM100A", "PM100USB", "PM400", "PM16 series",
    }  # fmt: skip


def profile_with(tmp_path, radiometer):
    """The sim profile with this radiometer: a table, or a top-level key before the tables."""
    text = SIM.split("[radiometer]")[0] + "[sim]\n" + SIM.split("[sim]\n")[1]
    if radiometer.startswith("["):
        text += radiometer
    else:
        text = text.replace('name = "sim"\n', f'name = "sim"\n{radiometer}', 1)
    path = tmp_path / "bench.toml"
    path.write_text(text)
    return str(path)


def test_a_profile_with_radiometer_pm100_opens_it(tmp_path, monkeypatch):
    fake = FakePM100("P0012345")
    monkeypatch.setattr(pm100, "_find_meters", lambda: [fake])
    bench = load_bench(profile_with(tmp_path, 'radiometer = "pm100"\n'), seed=1)
    try:
        assert isinstance(bench.radiometer, PM100) and bench.radiometer.model == "PM100D"
        assert bench.settings["drivers"]["radiometer"] == "pm100"
        # the aperture defaults to the camera pupil, f / F#: 25 mm / 2.8
        assert bench.radiometer.aperture_mm == pytest.approx(25.0 / 2.8)
        assert bench.radiometer.read().watts == pytest.approx(fake.power_w + fake.dark_w)
    finally:
        bench.close()
    assert fake.disposed  # the interface is given back when the bench closes
    table = '[radiometer]\ndriver = "pm100"\nserial_number = "P0012345"\nwavelength_nm = 633.0\n'
    bench = load_bench(profile_with(tmp_path, table + "averages = 10\n"), seed=1)
    assert (fake.wavelength_nm, fake.averages) == (633.0, 10)
    bench.close()


@pytest.mark.parametrize(
    "table, message",
    [
        ('[radiometer]\ndriver = "pm100"\naverage = 3\n', r"unknown key\(s\) average"),
        ('[radiometer]\ndriver = "pm100"\nwavelength_nm = 5.0\n', "must be in 185..25000"),
        ('[radiometer]\ndriver = "pm100"\naperture_mm = 0.0\n', "must be > 0"),
        ('radiometer = "pm99"\n', "must be one of sim, pm100"),
        ('[radiometer]\ndriver = "sim"\nwavelength_nm = 300.0\n', "must be in 400..1100"),
    ],
)
def test_malformed_radiometer_tables_name_the_key(tmp_path, table, message):
    with pytest.raises(ProfileError, match=message):
        parse_profile(profile_with(tmp_path, table))


def test_an_absent_meter_is_a_device_not_found(tmp_path, monkeypatch):
    monkeypatch.setattr(pm100, "_find_meters", lambda: [])
    with pytest.raises(DeviceNotFoundError, match="no Thorlabs PM100-series console"):
        load_bench(profile_with(tmp_path, 'radiometer = "pm100"\n'), seed=1)
