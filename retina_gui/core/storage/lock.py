"""One writer per directory: an advisory lock file naming its holder.

A campaign or a calibration session writes its directory for minutes or hours; a second run on
the same directory would interleave log lines and overwrite frames. `directory_lock` creates
`.retina.lock` exclusively (O_EXCL) with the holder's pid, host, start time and purpose, and
removes it when the work ends, however it ends. A lock whose holder is gone (same host, pid no
longer running) is stale: it is taken over and said so in the new lock's record. The holder, the
directory's one writer, first removes the temporary files of writes a crash cut short.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import remove_leftovers

LOCK_NAME = ".retina.lock"


class DirectoryBusyError(RetinaError):
    """Another run is writing this directory."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _holder(path: Path) -> dict:
    try:
        holder = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _stale(holder: dict) -> bool:
    """The holder ran on this host and is gone (a lock of another host is never taken)."""
    pid = holder.get("pid")
    return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not _alive(pid)


@contextmanager
def directory_lock(directory: str | Path, purpose: str) -> Iterator[Path]:
    """Hold `directory` for `purpose` while the block runs; DirectoryBusyError naming the holder
    when another live run holds it."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with _held(directory / LOCK_NAME, directory, purpose) as path:
        remove_leftovers(directory)
        yield path


@contextmanager
def file_lock(path: str | Path, purpose: str) -> Iterator[Path]:
    """Hold the output file `path` for `purpose` (a run that rewrites it as it goes): the lock is
    `.<name>.retina.lock` beside it, so other files of its directory stay free."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _held(path.parent / f".{path.name}{LOCK_NAME}", path, purpose) as lock:
        yield lock


@contextmanager
def _held(path: Path, what: Path, purpose: str) -> Iterator[Path]:
    record = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "purpose": purpose,
    }
    for _attempt in range(2):
        try:
            handle = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _holder(path)
            if _stale(holder):
                record["took_over_from"] = holder
                path.unlink(missing_ok=True)
                continue
            raise DirectoryBusyError(
                f"{what} is in use by {holder.get('purpose', 'another run')} (pid "
                f"{holder.get('pid', '?')} on {holder.get('host', '?')} since "
                f"{holder.get('started', '?')}): wait for it to end, or choose another "
                f"{'directory' if what.is_dir() else 'output'} (if that run is gone, delete {path})"
            ) from None
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            json.dump(record, stream)
        break
    else:  # pragma: no cover - another run retook the stale lock between our two attempts
        raise DirectoryBusyError(f"{what} was taken by another run just now; try again")
    try:
        yield path
    finally:
        if _holder(path).get("pid") == os.getpid():
            path.unlink(missing_ok=True)
