"""The `kind` and `format_version` every workbench JSON document carries, checked in one place."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from retina_gui import __version__
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields

OTHER_VERSION_ADVICE = "open it with a matching workbench version"


def check_document(
    document: Any, kind: str, version: int, path: Path | str, what: str, advice: str
) -> dict:
    """`document` when it is a JSON object of `kind` at `version`; else a RetinaError naming
    `path`, what it should be and `advice` (what to do with a file of another version)."""
    if not isinstance(document, dict) or document.get("kind") != kind:
        raise RetinaError(f"{path} is not a {what} (its kind must be {kind!r})")
    found = document.get("format_version")
    if found != version:
        raise RetinaError(
            f"{path} has {what} format_version {found!r}; this workbench reads {version}: {advice}"
        )
    return document


def document_header(kind: str, version: int) -> dict[str, Any]:
    """The keys every document the workbench writes opens with: its kind, its format version and
    the version of the workbench that wrote it."""
    return {"kind": kind, "format_version": version, "workbench_version": __version__}


def read_header(fields: Fields) -> str:
    """Take the header keys of a checked document; the workbench version that wrote it ("" in
    files older than the key)."""
    fields.get("kind", str)
    fields.get("format_version", int)
    return fields.get("workbench_version", str, "")
