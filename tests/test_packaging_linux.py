"""Linux integration: udev rules for every USB vendor the drivers know, the desktop entry, its
icon and AppStream metadata agreeing with the package, and the install script doing what it
says."""

import configparser
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from hardware.drivers.usb_discovery import (
    FTDI_VENDOR,
    KNOWN_VENDORS,
    PM100_PRODUCTS,
    THORLABS_APT_PRODUCT,
    THORLABS_VENDOR,
)
from retina_gui import __version__

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGING = ROOT / "packaging"
RULES = PACKAGING / "udev" / "70-retina-workbench.rules"
METAINFO = PACKAGING / "io.github.retina_workbench.workbench.metainfo.xml"
DESKTOP = PACKAGING / "retina-gui.desktop"
ICON = PACKAGING / "retina-workbench.svg"
SCRIPT = PACKAGING / "install-linux.sh"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
# KEY{attribute}OP"value", the form of every assignment and match of a udev rule
UDEV_PAIR = re.compile(r'([A-Z]+)(?:\{(\w+)\})?(==|!=|\+=|-=|:=|=)"([^"]*)"')


def rules() -> list[dict[str, tuple[str, str]]]:
    """Each rule line as {KEY or KEY{attr}: (operator, value)}; every part must parse."""
    parsed = []
    for line in RULES.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split(", ")
        pairs = [UDEV_PAIR.fullmatch(part) for part in parts]
        assert all(pairs), line
        parsed.append({(m[1] + (f"{{{m[2]}}}" if m[2] else "")): (m[3], m[4]) for m in pairs if m})
    return parsed


def test_udev_rules_cover_every_vendor_the_drivers_know():
    by_vendor = {}
    for rule in rules():
        vendor = rule.get("ATTR{idVendor}") or rule.get("ATTRS{idVendor}")
        assert vendor and vendor[0] == "==", rule
        assert rule["GROUP"] == ("=", "plugdev") and rule["MODE"] == ("=", "0660")
        assert rule["TAG"] == ("+=", "uaccess")
        by_vendor.setdefault(vendor[1], []).append(rule)
    assert set(by_vendor) == {f"{v:04x}" for v in [FTDI_VENDOR, *KNOWN_VENDORS]}
    apt = by_vendor[f"{FTDI_VENDOR:04x}"]  # the USB device and its serial port, nothing else
    assert [r["SUBSYSTEM"][1] for r in apt] == ["usb", "tty"]
    assert all(
        (r.get("ATTR{idProduct}") or r.get("ATTRS{idProduct}"))[1] == f"{THORLABS_APT_PRODUCT:04x}"
        for r in apt
    )


def test_udev_rules_open_every_pm100_to_the_group():
    thorlabs = [r for r in rules() if r.get("ATTRS{idVendor}") == ("==", f"{THORLABS_VENDOR:04x}")]
    usbtmc = {r["ATTRS{idProduct}"][1] for r in thorlabs if r["KERNEL"] == ("==", "usbtmc*")}
    assert usbtmc == {f"{product:04x}" for product in PM100_PRODUCTS}
    device = [r for r in rules() if r.get("ATTR{idVendor}") == ("==", f"{THORLABS_VENDOR:04x}")]
    assert [r["SUBSYSTEM"][1] for r in device] == ["usb"] and "ATTR{idProduct}" not in device[0]


def test_the_appstream_metadata_agrees_with_the_package():
    root = ET.parse(METAINFO).getroot()
    assert (root.tag, root.get("type")) == ("component", "desktop-application")
    assert root.findtext("id") == METAINFO.name.removesuffix(".metainfo.xml")
    assert root.findtext("project_license") == PYPROJECT["license"]
    assert root.findtext("metadata_license") == "CC0-1.0"
    assert root.findtext("name") == "RETINA workbench"
    summary = root.findtext("summary")
    assert 10 < len(summary) < 80 and not summary.endswith(".")
    assert len(root.findall("description/p")) >= 2
    launchable = root.find("launchable")
    assert launchable.get("type") == "desktop-id" and (PACKAGING / launchable.text).is_file()
    assert root.findtext("icon") == ICON.stem
    binaries = {b.text for b in root.findall("provides/binary")}
    assert binaries == set(PYPROJECT["scripts"]) | set(PYPROJECT["gui-scripts"])
    release = root.find("releases/release")
    assert release.get("version") == __version__
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{__version__}] - {release.get('date')}\n" in changelog


@pytest.mark.skipif(shutil.which("appstreamcli") is None, reason="no appstreamcli")
def test_appstreamcli_validates_the_metadata():
    done = subprocess.run(
        ["appstreamcli", "validate", "--no-net", "--pedantic", str(METAINFO)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_desktop_entry_starts_the_gui_with_its_icon():
    entry = configparser.ConfigParser(interpolation=None)
    entry.optionxform = str
    entry.read(DESKTOP)
    desktop = entry["Desktop Entry"]
    assert desktop["Type"] == "Application" and desktop["Exec"] in PYPROJECT["gui-scripts"]
    assert desktop["Icon"] == ICON.stem
    assert desktop["Categories"].endswith(";") and desktop["Keywords"].endswith(";")
    svg = ET.parse(ICON).getroot()
    assert svg.tag == "{http://www.w3.org/2000/svg}svg"
    assert svg.get("viewBox") == "0 0 128 128" and len(list(svg)) > 3


def install(tmp_path, *options):
    env = {k: v for k, v in os.environ.items() if k != "SUDO_USER"}
    env["XDG_DATA_HOME"] = str(tmp_path / "data")
    return subprocess.run(
        ["bash", str(SCRIPT), *options], env=env, capture_output=True, text=True, timeout=30
    )


def test_the_install_script_says_what_it_would_change_and_changes_nothing(tmp_path):
    done = install(tmp_path, "--dry-run")
    assert done.returncode == 0, done.stderr
    assert f"install -D -m 644 {RULES} /etc/udev/rules.d/70-retina-workbench.rules" in done.stdout
    assert f"{tmp_path}/data/applications/retina-gui.desktop" in done.stdout
    assert "(dry run: nothing was changed)" in done.stdout
    assert not (tmp_path / "data").exists()


def test_the_install_script_installs_the_desktop_files_without_root(tmp_path):
    done = install(tmp_path, "--no-rules")
    assert done.returncode == 0, done.stderr
    assert "sudo" not in done.stdout and "udev" not in done.stdout
    data = tmp_path / "data"
    for source, target in [
        (DESKTOP, data / "applications" / DESKTOP.name),
        (ICON, data / "icons" / "hicolor" / "scalable" / "apps" / ICON.name),
        (METAINFO, data / "metainfo" / METAINFO.name),
    ]:
        assert target.read_bytes() == source.read_bytes()
    refused = install(tmp_path, "--everything")
    assert refused.returncode == 2 and "unknown option --everything" in refused.stderr
