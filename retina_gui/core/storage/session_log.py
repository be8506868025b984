"""A session log written to disk as it happens: one JSON object per line (JSON Lines).

The first line is a header with `format_version`, the bench and the start time; every later line
is an event `{"t": unix seconds, "event": name, ...fields}`. Each line is flushed when written, so
a crash loses nothing that was already recorded.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, TextIO

from retina_gui.core.storage.documents import (
    OTHER_VERSION_ADVICE,
    check_document,
    document_header,
)
from retina_gui.core.storage.schema import Fields, read_json_lines

FORMAT_VERSION = 1
KIND = "retina-session-log"


class SessionLog:
    """An open log file; `record()` appends and flushes one event."""

    def __init__(self, path: Path, stream: TextIO):
        self.path = path
        self._stream = stream

    @classmethod
    def create(cls, directory: Path, **header: Any) -> SessionLog:
        """Open a new log `session-<UTC time>.jsonl` in `directory` with `header` fields."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        now = time.time()
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now))
        path = directory / f"session-{stamp}.jsonl"
        suffix = 1
        while path.exists():
            suffix += 1
            path = directory / f"session-{stamp}-{suffix}.jsonl"
        log = cls(path, path.open("w", encoding="utf-8"))
        log._write({**document_header(KIND, FORMAT_VERSION), "started": now, **header})
        return log

    def record(self, event: str, **fields: Any) -> None:
        self._write({"t": time.time(), "event": event, **fields})

    def close(self) -> None:
        self._stream.close()

    def _write(self, entry: dict[str, Any]) -> None:
        self._stream.write(json.dumps(entry, default=float) + "\n")
        self._stream.flush()


def read_session_log(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The header and the events of a log file; RetinaError when it is not one we can read.
    An event cut short by a crash (the last line, half written) is left out."""
    path = Path(path)
    entries = read_json_lines(path, "session log")
    header = entries[0] if entries else None
    check_document(header, KIND, FORMAT_VERSION, path, "session log", OTHER_VERSION_ADVICE)
    Fields(path, "line 1", header).get("started", float, check=_time_problem)
    for number, entry in enumerate(entries[1:], start=2):
        event = Fields(path, f"event {number}", entry, "the log is corrupt")
        event.get("t", float, check=_time_problem)
        event.get("event", str, check=lambda name: None if name else "must not be empty")
    return entries[0], entries[1:]


def _time_problem(seconds: float) -> str | None:
    return None if seconds >= 0 else "must be a time in Unix seconds (>= 0)"
