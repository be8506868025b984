"""Session files: which bench, which tab, and each panel's inputs, as JSON with a format_version."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import OTHER_VERSION_ADVICE, check_document

FORMAT_VERSION = 1
KIND = "retina-workbench-session"


@dataclass
class Session:
    profile: str = "sim"
    seed: int | None = None
    current_panel: str = ""
    panels: dict[str, dict[str, Any]] = field(default_factory=dict)


def save_session(path: Path, session: Session) -> None:
    document = {
        "format_version": FORMAT_VERSION,
        "kind": KIND,
        "bench": {"profile": session.profile, "seed": session.seed},
        "current_panel": session.current_panel,
        "panels": session.panels,
    }
    write_text_atomic(path, json.dumps(document, indent=2))  # never a half-written session


def load_session(path: Path) -> Session:
    """Read a session file; RetinaError naming the file and the problem otherwise."""
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise RetinaError(
            f"{path} is not a session file: {error.msg} at line {error.lineno}"
        ) from None
    check_document(document, KIND, FORMAT_VERSION, path, "session file", OTHER_VERSION_ADVICE)
    bench = document.get("bench") or {}
    panels = document.get("panels") or {}
    if not isinstance(bench, dict) or not isinstance(panels, dict):
        raise RetinaError(f"{path}: 'bench' and 'panels' must be JSON objects")
    seed = bench.get("seed")
    return Session(
        profile=str(bench.get("profile") or "sim"),
        seed=int(seed) if seed is not None else None,
        current_panel=str(document.get("current_panel") or ""),
        panels={str(k): v for k, v in panels.items() if isinstance(v, dict)},
    )
