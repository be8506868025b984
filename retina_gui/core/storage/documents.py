"""The `kind` and `format_version` every workbench JSON document carries, checked in one place."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from retina_gui.core.errors import RetinaError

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
