"""Where the workbench keeps its data when the user names no place: the per-user application
data directory (the one the GUI's QStandardPaths.AppDataLocation gives for RETINA/workbench)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ORGANISATION, APPLICATION = "RETINA", "workbench"


def data_dir() -> Path:
    """~/.local/share/RETINA/workbench on Linux ($XDG_DATA_HOME honoured), the platform's
    application data folder elsewhere."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / ORGANISATION / APPLICATION


def cache_dir() -> Path:
    """~/.cache/RETINA/workbench on Linux ($XDG_CACHE_HOME honoured), the platform's cache folder
    elsewhere."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
        return base / ORGANISATION / APPLICATION / "Cache"
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / ORGANISATION / APPLICATION


def new_session_dir(kind: str, name: str) -> Path:
    """A fresh directory name for a `kind` of session (e.g. calibration-sessions) of `name`."""
    return data_dir() / kind / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
