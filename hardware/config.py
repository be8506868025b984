"""Reading and checking the TOML files of the hardware layer (bench profiles, camera presets).

Every check raises ProfileError naming the file, the key and the fix.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from hardware.base import ProfileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

FORMAT_VERSION = 1
REQUIRED = object()
KINDS = {"benches": "bench profile", "cameras": "camera preset"}
# resources/ is shipped beside hardware/, in a checkout and in an installed wheel alike
RESOURCES = Path(__file__).resolve().parents[1] / "resources"


def resource_file(folder: str, name_or_path: str) -> Path:
    """A shipped resources/<folder>/<name>.toml, or name_or_path itself when it is a file path."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.parent != Path("."):
        if not candidate.is_file():
            raise ProfileError(f"{candidate}: no such file; give an existing .toml path")
        return candidate
    shipped = RESOURCES / folder / f"{name_or_path}.toml"
    if not shipped.is_file():
        known = ", ".join(shipped_names(folder)) or "none"
        raise ProfileError(
            f"no {KINDS.get(folder, folder)} named '{name_or_path}' (shipped: {known}); "
            "give one of these names or a path to a .toml file"
        )
    return shipped


def shipped_names(folder: str) -> list[str]:
    directory = RESOURCES / folder
    return sorted(p.stem for p in directory.glob("*.toml"))


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file and check its format_version."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ProfileError(f"{path}: cannot be read as TOML ({error}); fix the syntax") from error
    version = data.pop("format_version", None)
    if version != FORMAT_VERSION:
        raise ProfileError(
            f"{path}: format_version is {version!r}, this workbench reads {FORMAT_VERSION}; "
            f"set format_version = {FORMAT_VERSION} (and check the keys) or upgrade the workbench"
        )
    return data


class Section:
    """One TOML table being read: typed look-ups and a final check for unknown keys."""

    def __init__(self, path: Path, where: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise ProfileError(f"{path}: [{where}] must be a table, got {type(data).__name__}")
        self.path, self.where, self.data = path, where, data
        self._used: set[str] = set()

    def _fail(self, key: str, problem: str) -> ProfileError:
        where = f"[{self.where}] " if self.where else ""
        return ProfileError(f"{self.path}: {where}{key}: {problem}")

    def _bad_value(self, key: str, problem: str) -> ProfileError:
        return self._fail(key, f"{problem}; correct the value in the profile")

    def _child(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def table(self, key: str, default: Any = REQUIRED) -> Section:
        self._used.add(key)
        if key not in self.data:
            if default is REQUIRED:
                raise ProfileError(f"{self.path}: [{self._child(key)}] is missing; add the table")
            return Section(self.path, self._child(key), default)
        return Section(self.path, self._child(key), self.data[key])

    def _lookup(self, key: str, default: Any) -> tuple[bool, Any]:
        """(present, value or default); a missing required key raises."""
        self._used.add(key)
        if key in self.data:
            return True, self.data[key]
        if default is REQUIRED:
            raise self._fail(key, "missing; add it")
        return False, default

    def get(self, key: str, kind: type | tuple, default: Any = REQUIRED, check=None) -> Any:
        """The value of key, converted to kind; check(value) -> problem text or None."""
        present, value = self._lookup(key, default)
        if not present:
            return value
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            raise self._bad_value(key, f"must be {name}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self._bad_value(key, f"must be finite, got {value!r}")
        problem = check(value) if check else None
        if problem:
            raise self._bad_value(key, f"{problem} (got {value!r})")
        return value

    def floats(self, key: str, length: int | None = None, default: Any = REQUIRED) -> tuple:
        present, value = self._lookup(key, default)
        if not present:
            return value
        ok = isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
        if not ok or (length is not None and len(value) != length):
            size = f"{length} " if length is not None else ""
            raise self._bad_value(key, f"must be a list of {size}numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def done(self) -> None:
        """Raise on keys nobody asked for (typos, keys of another driver)."""
        unknown = sorted(set(self.data) - self._used)
        if unknown:
            allowed = ", ".join(sorted(self._used)) or "none"
            where = f"[{self.where}] " if self.where else ""
            raise ProfileError(
                f"{self.path}: {where}unknown key(s) {', '.join(unknown)}; "
                f"known keys here: {allowed}; fix the spelling or remove them"
            )


def positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def one_of(choices: Iterable[str]) -> Callable[[str], str | None]:
    options = tuple(choices)
    return lambda value: None if value in options else f"must be one of {', '.join(options)}"
