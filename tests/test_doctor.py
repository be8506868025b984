"""`retina doctor`: the sim profile passes on a headless machine, a lab profile without its
devices names each one with its fix and exits 1, and each check reads what it finds."""

import json
import os
from collections import namedtuple
from pathlib import Path
from types import SimpleNamespace

import pytest

from retina_gui.cli import main
from retina_gui.doctor import devices, machine, qt
from retina_gui.doctor.qt import DisplayWanted, screens_check

CHECKS = ["workbench", "qt_platform_plugin", "screens", "usb_devices", "serial_ports"]
LAB_DEVICES = ["stage.relay", "stage.collimator", "stage.camera", "camera", "probe"]
TAIL = ["gentl_producers", "opencv_backends", "disk", "clock"]


@pytest.fixture
def headless(monkeypatch, tmp_path):
    """No display (as in CI), no USB serial port, no video device, data under tmp_path."""
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setattr(devices, "comports", lambda: [])
    monkeypatch.setattr(devices, "DEV", tmp_path / "dev")


def doctor(capsys, *argv):
    code = main(["doctor", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_the_sim_profile_passes_headless(headless, capsys):
    code, result = doctor(capsys, "--bench", "sim")
    assert code == 0 and result["ok"] is True and result["bench"] == "sim"
    assert [c["name"] for c in result["checks"]] == CHECKS + TAIL
    for check in result["checks"]:
        assert check["status"] in ("ok", "warn", "fail") and check["detail"]
        assert not (check["needed"] and check["status"] == "fail"), check
        assert check["status"] == "ok" or check["fix"], check  # every problem says its fix
    screens = result["checks"][2]
    assert (screens["status"], screens["needed"]) == ("warn", False)
    assert "no display" in screens["detail"]
    assert [c["name"] for c in result["checks"] if c["needed"]] == ["disk"]


def test_the_lab_profile_without_devices_names_each_one_and_fails(headless, capsys):
    code, result = doctor(capsys, "--bench", "lab-example")
    checks = {c["name"]: c for c in result["checks"]}
    assert code == 1 and result["ok"] is False
    assert list(checks) == CHECKS + LAB_DEVICES + TAIL
    failed = [name for name, c in checks.items() if c["status"] == "fail"]
    assert failed == ["screens", *LAB_DEVICES]
    for role, serial in (("relay", "27000001"), ("collimator", "27000002"), ("camera", "27000003")):
        check = checks[f"stage.{role}"]
        assert f"no APT controller with serial number {serial}" in check["detail"]
        assert f"serial_number in [stages.{role}]" in check["fix"] and check["needed"]
    assert "no camera at" in checks["camera"]["detail"] and "video0" in checks["camera"]["detail"]
    assert "correct index in [camera]" in checks["camera"]["fix"]
    assert checks["probe"]["detail"].startswith("no serial port /dev/ttyACM0")
    assert "correct port in [probe] of" in checks["probe"]["fix"]
    assert "lab-example.toml" in checks["probe"]["fix"]
    assert checks["qt_platform_plugin"]["needed"] and checks["screens"]["needed"]


def test_the_text_report_gives_each_fix(headless, capsys):
    assert main(["doctor", "--bench", "lab-example"]) == 1
    out = capsys.readouterr().out
    assert "  stage.relay:\n    status: fail (needed by the profile)\n" in out
    assert out.count("    fix: ") >= len(LAB_DEVICES) + 1


def apt_port(serial, device="/dev/ttyUSB0"):
    return SimpleNamespace(device=device, vid=0x0403, pid=0xFAF0, serial_number=serial)


def test_an_apt_controller_is_found_by_its_serial_number(monkeypatch):
    monkeypatch.setattr(devices, "comports", lambda: [apt_port("27000009"), apt_port("27000001")])
    monkeypatch.setattr(devices, "may_open", lambda node: True)
    found = devices.apt_stage_check("relay", "27000001", "lab.toml")
    assert (found.status, found.detail) == ("ok", "APT controller at " + devices._port_text(
        apt_port("27000001")
    ))  # fmt: skip
    other = devices.apt_stage_check("relay", "27000002", "lab.toml")
    assert other.status == "fail" and "serial 27000009" in other.detail


def test_a_device_this_user_may_not_open_points_to_the_install_script(monkeypatch):
    monkeypatch.setattr(devices, "comports", lambda: [apt_port("27000001")])
    monkeypatch.setattr(devices, "may_open", lambda node: False)
    script = Path(__file__).resolve().parents[1] / "packaging" / "install-linux.sh"
    assert script.is_file() and os.access(script, os.X_OK)
    monkeypatch.setattr(devices, "INSTALL_SCRIPT", script)  # run from the source tree
    check = devices.apt_stage_check("relay", "27000001", "lab.toml")
    assert check.status == "fail" and check.detail.endswith("no permission")
    assert check.fix.startswith(f"run {script} ")
    # an installed workbench has no packaging/ beside it: the fix names the source's script
    monkeypatch.setattr(devices, "INSTALL_SCRIPT", Path("/nonexistent/install-linux.sh"))
    fix = devices.apt_stage_check("relay", "27000001", "lab.toml").fix
    assert fix.startswith("run the workbench source's packaging/install-linux.sh ")
    ports = devices.serial_check(True)
    assert ports.status == "fail" and "(no permission)" in ports.detail


SCREENS = [
    {"name": "eDP-1", "width": 2560, "height": 1440},
    {"name": "HDMI-1", "width": 1920, "height": 1200},
]


@pytest.mark.parametrize(
    ("screen", "status", "words"),
    [
        (1, "ok", "screen 1 is the display"),
        ("HDMI-1", "ok", "screen 'HDMI-1' is the display"),
        (0, "fail", "the profile's screen 0 is not 1920x1200"),
        ("DP-3", "fail", "the profile's screen 'DP-3' is not there"),
    ],
)
def test_the_screen_with_the_display_size_is_named(monkeypatch, screen, status, words):
    monkeypatch.delenv("QT_QPA_PLATFORM", raising=False)
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(qt, "list_screens", lambda: SCREENS)
    check = screens_check(DisplayWanted(1920, 1200, screen), True, "lab.toml")
    assert check.status == status and words in check.detail
    assert "1 'HDMI-1' 1920x1200 (the display's size)" in check.detail
    assert check.fix == (
        "" if status == "ok" else 'set screen = 1 (or "HDMI-1") in [display] of lab.toml'
    )


def test_the_screens_are_listed_by_qt_in_a_child_process(monkeypatch):
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    screens = qt.list_screens()
    assert len(screens) >= 1 and screens[0]["width"] > 0 and screens[0]["height"] > 0


def test_free_disk_is_measured_where_campaigns_go(monkeypatch, tmp_path):
    assert machine.disk_check(tmp_path / "new" / "campaigns").detail.endswith("MB)")
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(machine.shutil, "disk_usage", lambda path: usage(1e12, 1e12, 0.4e9))
    check = machine.disk_check(tmp_path)
    assert (check.status, check.needed) == ("fail", True)
    assert check.detail.startswith(f"0.4 GB free for {tmp_path} (about 267 star frames")


@pytest.mark.parametrize(
    ("answer", "status", "words"),
    [
        ("yes", "ok", "; synchronised (NTP)"),
        ("no", "warn", "not synchronised (NTP)"),
        ("", "warn", ""),
    ],
)
def test_the_clock_reads_timedatectl(monkeypatch, tmp_path, answer, status, words):
    if answer:
        tool = tmp_path / "timedatectl"
        tool.write_text(f"#!/bin/sh\necho {answer}\n")
        tool.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    check = machine.clock_check()
    assert check.status == status and check.detail.endswith(words or ")")
    assert ("set-ntp true" in check.fix) == (answer == "no")


def test_gentl_producers_are_the_cti_files_on_the_path(monkeypatch, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "vendor.cti").write_bytes(b"")
    (tmp_path / "a" / "readme.txt").write_text("")
    monkeypatch.setenv(devices.GENTL_VARIABLE, os.pathsep.join([str(tmp_path / "a"), "/nowhere"]))
    assert devices.gentl_check().detail == f"1 producer(s): {tmp_path / 'a' / 'vendor.cti'}"
    monkeypatch.setenv(devices.GENTL_VARIABLE, str(tmp_path))
    assert devices.gentl_check().status == "warn"


def usb_meter(serial, product=0x8078):
    return SimpleNamespace(
        idVendor=0x1313, idProduct=product, bDeviceClass=0, iSerialNumber=3,
        serial_number=serial, bus=1, address=7,
    )  # fmt: skip


def test_a_pm100_is_found_by_its_serial_number(monkeypatch):
    meters = [usb_meter("P0000001"), usb_meter("P0000002", 0x8072)]
    monkeypatch.setattr(devices, "_find_usb", lambda: (meters, None))
    monkeypatch.setattr(devices, "may_open", lambda node: True)
    found = devices.pm100_check("P0000002", "lab.toml")
    assert found.status == "ok" and found.detail.startswith("Thorlabs PM100USB (serial P0000002)")
    assert found.detail.endswith("/bus/usb/001/007")
    absent = devices.pm100_check("P0000003", "lab.toml")
    assert absent.status == "fail" and "seen: Thorlabs PM100D (serial P0000001)" in absent.detail
    assert "[radiometer] of lab.toml" in absent.fix
    assert "give serial_number" in devices.pm100_check(None, "lab.toml").fix
    monkeypatch.setattr(devices, "may_open", lambda node: False)
    closed = devices.pm100_check("P0000001", "lab.toml")
    assert closed.status == "fail" and closed.fix == devices.permission_fix()


def test_a_profile_with_a_pm100_has_its_doctor_check(headless, capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(devices, "_find_usb", lambda: ([], None))
    sim = Path(__file__).resolve().parents[1] / "resources" / "benches" / "sim.toml"
    text = sim.read_text().replace("[radiometer]\n", '[radiometer]\nserial_number = "P1"\n')
    profile = tmp_path / "bench.toml"
    profile.write_text(
        text.replace('driver = "sim"\nwavelength_nm', 'driver = "pm100"\nwavelength_nm')
    )
    code, result = doctor(capsys, "--bench", str(profile))
    checks = {c["name"]: c for c in result["checks"]}
    assert (
        code == 1 and checks["radiometer"]["status"] == "fail" and checks["usb_devices"]["needed"]
    )
    assert (
        "no Thorlabs PM100-series power meter with serial number P1"
        in checks["radiometer"]["detail"]
    )
