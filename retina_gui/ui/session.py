"""Session files: which bench, which tab, and each panel's inputs, as JSON with a format_version."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import (
    OTHER_VERSION_ADVICE,
    check_document,
    document_header,
    read_header,
)
from retina_gui.core.storage.schema import Fields, read_json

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
        **document_header(KIND, FORMAT_VERSION),
        "bench": {"profile": session.profile, "seed": session.seed},
        "current_panel": session.current_panel,
        "panels": session.panels,
    }
    write_text_atomic(path, json.dumps(document, indent=2))  # never a half-written session


def load_session(path: Path) -> Session:
    """Read a session file; RetinaError naming the file, the key and the problem otherwise."""
    path = Path(path)
    document = read_json(path, "session file")
    check_document(document, KIND, FORMAT_VERSION, path, "session file", OTHER_VERSION_ADVICE)
    root = Fields(path, "", document, "save the session again")
    read_header(root)
    bench = root.table("bench", {})
    profile = bench.get("profile", str, "sim", check=lambda p: None if p else "must not be empty")
    seed = bench.get("seed", (int, type(None)), None, check=_seed_problem)
    bench.done()
    current_panel = root.get("current_panel", str, "")
    panels = root.table("panels", {})
    states = {name: _panel_state(panels.table(name)) for name in panels.names()}
    root.done()
    return Session(profile=profile, seed=seed, current_panel=current_panel, panels=states)


def _seed_problem(seed: int | None) -> str | None:
    return None if seed is None or 0 <= seed < 2**32 else "must be in 0..2**32 - 1"


def _panel_state(state: Fields) -> dict[str, Any]:
    """A panel's inputs: strings, booleans, numbers a widget holds (finite, integers within a
    32-bit int), and lists and objects of them."""
    for key in state.names():
        _check_input(state, key, state.data[key])
    return state.data


def _check_input(state: Fields, key: Any, value: Any) -> None:
    if isinstance(value, list):
        for i, item in enumerate(value):
            _check_input(state, f"{key}[{i}]", item)
    elif isinstance(value, dict):
        for name, item in value.items():
            _check_input(state, f"{key}.{name}", item)
    elif isinstance(value, float) and not math.isfinite(value):
        raise state.bad_value(key, f"must be a finite number, got {value!r}")
    elif isinstance(value, int) and not isinstance(value, bool) and not -(2**31) <= value < 2**31:
        raise state.bad_value(key, f"must be an integer of 32 bits, got {value!r}")


def check_panel_inputs(path: Path, session: Session, saved: dict[str, dict[str, Any]]) -> None:
    """Each input of a panel in `saved` (the states the panels save now) has the JSON type the
    panel saves it with (an integer standing for a float); RetinaError naming the key otherwise."""
    for name, state in session.panels.items():
        for key, value in state.items():
            if key in saved.get(name, {}) and _kind(value) != _kind(saved[name][key]):
                expected = _kind(saved[name][key])
                raise RetinaError(
                    f"{path}: 'panels.{name}.{key}': must be {expected}, got {_kind(value)} "
                    f"{value!r:.60}; save the session again"
                )


def _kind(value: Any) -> str:
    for kind, name in (
        (bool, "a boolean"),
        (str, "a string"),
        (list, "a list"),
        (dict, "an object"),
    ):
        if isinstance(value, kind):
            return name
    return "a number" if isinstance(value, int | float) else "null"
