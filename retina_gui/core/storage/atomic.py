"""Files written whole or not at all: a reader (or a restart after a crash) finds the old file or
the new one, never a part of one.

The content goes to a temporary file beside the target (same directory, so the rename stays on
one file system, with the target's extension, so writers that choose the format by it still
do), is flushed and fsynced, then renamed over the target (`os.replace`, atomic on POSIX and
Windows) and the directory entry fsynced. On any error the temporary file is removed and the
target left as it was.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from retina_gui.core.errors import RetinaError

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # read once, at import: the process's umask
FILE_MODE = 0o666 & ~_UMASK  # a new file's mode, as open() gives it (mkstemp's is 0600)
PART = ".part"  # in the name of a temporary file being written: .<stem>.<random>.part<suffix>


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write the whole of `path` to; renamed over it on success."""
    target = Path(path)
    if target.exists() and not target.is_file():  # a rename would replace a directory or device
        raise RetinaError(f"{target} is not a regular file; write to a file path instead")
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f"{PART}{target.suffix}", dir=target.parent
    )
    os.close(handle)
    temporary = Path(name)
    os.chmod(temporary, target.stat().st_mode & 0o7777 if target.exists() else FILE_MODE)
    try:
        yield temporary
        with open(temporary, "rb+") as written:
            os.fsync(written.fileno())
        os.replace(temporary, target)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        if isinstance(error, OSError) and error.errno == errno.ENOSPC:
            raise DiskFullError(disk_full_message(target)) from error
        raise
    _fsync_directory(target.parent)


def remove_leftovers(directory: str | Path) -> list[str]:
    """Remove the temporary files of writes a crash cut short in `directory` (their targets were
    left as they were); the names removed. Only the directory's one writer may call it."""
    removed = []
    for path in Path(directory).glob(f".*{PART}*"):
        if path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path.name)
    return removed


class DiskFullError(RetinaError, OSError):
    """A write that did not fit on its disk (nothing of it was left behind)."""


def free_mb(directory: str | Path) -> float:
    """Free space on the disk holding `directory`, in MB."""
    return shutil.disk_usage(directory).free / 1e6


def disk_full_message(target: Path) -> str:
    return (
        f"the disk is full: {target} could not be written ({free_mb(target.parent):.0f} MB free "
        f"on the disk of {target.parent}); free some space or write to another disk, then run "
        "again (what was already written is kept)"
    )


def _fsync_directory(directory: Path) -> None:
    """Make the rename itself durable (a no-op where directories cannot be opened)."""
    try:
        handle = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(handle)
    except OSError:
        pass
    finally:
        os.close(handle)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` whole or not at all."""
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` whole or not at all."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)
