"""A small TOML writer for fuzz tests: the tables, arrays and values the workbench's files hold,
non-finite floats included (nan, inf), so that mutated trees can be written back."""

from __future__ import annotations

import math
from typing import Any


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return '""'  # None has no TOML form: an empty string stands for it


def toml_key(key: Any) -> str:
    text = str(key)
    bare = text and all(c.isalnum() or c in "-_" for c in text)
    return text if bare else toml_value(text)


def toml_bytes(tree: Any, prefix: str = "") -> bytes:
    """`tree` as TOML: scalars and arrays first, then each sub-table under its [header]."""
    if not isinstance(tree, dict):
        return toml_value(tree).encode()
    lines, tables = [], []
    for key, value in tree.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{toml_key(key)} = {toml_value(value)}")
    text = "\n".join(lines) + "\n"
    for key, value in tables:
        name = f"{prefix}.{toml_key(key)}" if prefix else toml_key(key)
        text += f"\n[{name}]\n" + toml_bytes(value, name).decode()
    return text.encode()
