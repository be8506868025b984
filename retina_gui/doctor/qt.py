"""Qt on this machine: the xcb platform plugin's system libraries, and the screens."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hardware.drivers.qt_display import no_display_server
from retina_gui.doctor.libraries import install_hint, resolve
from retina_gui.doctor.report import Check, problem

PLUGIN = "qt_platform_plugin"
SCREENS = "screens"
SCREEN_TIMEOUT_S = 30.0
NO_SCREEN_PLATFORMS = ("offscreen", "minimal", "minimalegl")
REINSTALL_QT = "pip install --force-reinstall PySide6-Essentials (the wheel is incomplete)"
# Run in a child process: Qt aborts the process that cannot load its platform plugin.
LIST_SCREENS = """
import json, sys
from PySide6.QtGui import QGuiApplication
app = QGuiApplication(sys.argv[:1])
print(json.dumps([
    {"name": s.name(), "width": round(s.geometry().width() * s.devicePixelRatio()),
     "height": round(s.geometry().height() * s.devicePixelRatio())}
    for s in app.screens()
]))
"""


@dataclass(frozen=True)
class DisplayWanted:
    """The profile's display: its size in pixels, and its screen (qt driver) or None (sim)."""

    width: int
    height: int
    screen: int | str | None


def xcb_plugin() -> Path:
    """Qt's xcb platform plugin, in the plugin directory of the Qt that PySide6 loads."""
    from PySide6.QtCore import QLibraryInfo

    plugins = Path(QLibraryInfo.path(QLibraryInfo.LibraryPath.PluginsPath))
    return plugins / "platforms" / "libqxcb.so"


def _platform_note() -> str:
    chosen = os.environ.get("QT_QPA_PLATFORM")
    return f" (QT_QPA_PLATFORM={chosen} here: Qt uses that plugin instead)" if chosen else ""


def plugin_check(
    needed: bool, plugin: Path | None = None, search: Sequence[Path] | None = None
) -> Check:
    """Whether Qt's xcb plugin finds every library it needs (directly or through another),
    naming the missing ones and their packages; `search` replaces the system directories."""
    if sys.platform != "linux":
        return Check(PLUGIN, "ok", "not Linux: the PySide6 wheel carries what Qt needs", "", needed)
    plugin = plugin or xcb_plugin()
    if not plugin.is_file():
        return Check(PLUGIN, problem(needed), f"no xcb plugin at {plugin}", REINSTALL_QT, needed)
    resolution = resolve(plugin, search)
    if not resolution.missing:
        detail = f"{plugin.name} finds the {len(resolution.found)} libraries it needs"
        return Check(PLUGIN, "ok", detail + _platform_note(), "", needed)
    missing = sorted(resolution.missing)
    named = ", ".join(f"{s} (needed by {', '.join(resolution.missing[s])})" for s in missing)
    detail = f"Qt's xcb plugin {plugin} cannot load: missing {named}" + _platform_note()
    if any(s.startswith("libQt6") for s in missing):
        return Check(PLUGIN, problem(needed), detail, REINSTALL_QT, needed)
    return Check(PLUGIN, problem(needed), detail, install_hint(missing), needed)


def list_screens() -> list[dict]:
    """Each screen's name and size in device pixels, from Qt in a child process;
    RuntimeError with Qt's last words when it cannot start."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", LIST_SCREENS],
            capture_output=True,
            text=True,
            timeout=SCREEN_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"Qt did not start within {SCREEN_TIMEOUT_S:g} s") from None
    if done.returncode != 0:
        last = [line for line in done.stderr.splitlines() if line.strip()][-1:] or ["no output"]
        raise RuntimeError(f"Qt could not start (exit {done.returncode}: {last[0].strip()})")
    return json.loads(done.stdout.strip().splitlines()[-1])


def screens_check(wanted: DisplayWanted, needed: bool, profile: str) -> Check:
    """The screens, and which of them has the profile's display size (and is its screen)."""
    platform = os.environ.get("QT_QPA_PLATFORM", "").split(":")[0]
    fix = "run on the bench PC's desktop, or set DISPLAY to its session (e.g. DISPLAY=:0)"
    if platform in NO_SCREEN_PLATFORMS:
        detail = f"no display: QT_QPA_PLATFORM={platform} has no real screen"
        return Check(SCREENS, problem(needed), detail, f"unset QT_QPA_PLATFORM and {fix}", needed)
    if no_display_server() is not None:
        detail = "no display: neither DISPLAY nor WAYLAND_DISPLAY is set (an SSH session?)"
        return Check(SCREENS, problem(needed), detail, fix, needed)
    try:
        screens = list_screens()
    except RuntimeError as error:
        fix = f"see {PLUGIN}; then {fix}"
        return Check(SCREENS, problem(needed), f"no display: {error}", fix, needed)
    size = f"{wanted.width}x{wanted.height}"
    matching = [
        i
        for i, s in enumerate(screens)
        if (s["width"], s["height"]) == (wanted.width, wanted.height)
    ]
    listed = ", ".join(
        f"{i} '{s['name']}' {s['width']}x{s['height']}"
        + (" (the display's size)" if i in matching else "")
        for i, s in enumerate(screens)
    )
    detail = f"{len(screens)} screen(s): {listed or 'none'}"
    if wanted.screen is None:  # a simulated display: the screens are for the GUI only
        return Check(SCREENS, "ok", detail + ("" if matching else f"; none is {size}"), "", needed)
    chosen = next((i for i, s in enumerate(screens) if wanted.screen in (i, s["name"])), None)
    if chosen is not None and chosen in matching:
        return Check(
            SCREENS, "ok", f"{detail}; screen {wanted.screen!r} is the display", "", needed
        )
    if matching:
        other = screens[matching[0]]["name"]
        fix = f'set screen = {matching[0]} (or "{other}") in [display] of {profile}'
    else:
        fix = f"connect the microdisplay and set its native mode {size} in the OS display settings"
    detail += f"; the profile's screen {wanted.screen!r} " + (
        "is not there" if chosen is None else f"is not {size}"
    )
    return Check(SCREENS, problem(needed), detail, fix, needed)
