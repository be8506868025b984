"""The machine itself: free disk where campaigns are written, and the clock's synchronisation."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from retina_gui.core.storage.paths import data_dir
from retina_gui.doctor.report import Check

FRAME_MB = 1.5  # a compressed star frame on disk (README, campaigns)
FAIL_BELOW_GB = 1.0
WARN_BELOW_GB = 10.0
CLOCK_TIMEOUT_S = 5.0


def campaigns_dir() -> Path:
    """Where the GUI puts campaigns by default (<data dir>/campaigns)."""
    return data_dir() / "campaigns"


def disk_check(directory: Path | None = None) -> Check:
    """Free space and write access where campaigns go (needed by every profile)."""
    directory = directory or campaigns_dir()
    existing = directory.absolute()
    while not existing.exists():
        existing = existing.parent
    if not os.access(existing, os.W_OK):
        fix = f"make {existing} writable for you, or give campaigns another --out directory"
        return Check("disk", "fail", f"{directory}: {existing} is not writable", fix, True)
    free_gb = shutil.disk_usage(existing).free / 1e9
    detail = (
        f"{free_gb:.1f} GB free for {directory} (about {free_gb * 1e3 / FRAME_MB:.0f} star "
        f"frames of {FRAME_MB:g} MB)"
    )
    fix = f"free some space on the disk of {existing}, or write campaigns to another disk"
    if free_gb < FAIL_BELOW_GB:
        return Check("disk", "fail", detail, fix, True)
    if free_gb < WARN_BELOW_GB:
        return Check("disk", "warn", detail, fix, True)
    return Check("disk", "ok", detail, "", True)


def clock_check() -> Check:
    """Whether the clock is synchronised (NTP, through timedatectl); frames and logs carry its
    times."""
    now = time.strftime("%Y-%m-%d %H:%M:%S %z")
    fix = "enable time synchronisation: sudo timedatectl set-ntp true (systemd-timesyncd/chrony)"
    try:
        done = subprocess.run(
            ["timedatectl", "show", "--property=NTPSynchronized", "--value"],
            capture_output=True,
            text=True,
            timeout=CLOCK_TIMEOUT_S,
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        detail = f"local time {now}; the sync state is unknown (timedatectl: {error})"
        return Check("clock", "warn", detail, "check that NTP runs (chronyc tracking, ntpq -p)")
    state = done.stdout.strip()
    if done.returncode != 0 or state not in ("yes", "no"):
        why = (done.stderr.strip().splitlines() or [state or "no answer"])[-1]
        detail = f"local time {now}; the sync state is unknown (timedatectl: {why})"
        return Check("clock", "warn", detail, "check that NTP runs (chronyc tracking, ntpq -p)")
    if state == "no":
        return Check("clock", "warn", f"local time {now}; not synchronised (NTP)", fix)
    return Check("clock", "ok", f"local time {now}; synchronised (NTP)")
