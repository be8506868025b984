"""Reading and checking the workbench's text files: bounded UTF-8 text, TOML, and Section.

Section is the one checker of a parsed tree (a TOML table, a JSON object): typed, range-checked
look-ups and a final check for unknown keys. Every failure raises `Section.error` (ProfileError
here; the core's subclass raises RetinaError) naming the file, the key, what was found and the fix.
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
MAX_TEXT_BYTES = 16 * 2**20  # the largest workbench text file (the glass catalogue) is ~250 kB
MAX_DEPTH = 32  # deeper than any workbench file nests
MAX_PIXELS = 100_000  # more pixels along a side than any sensor or display has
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


def read_bytes(
    path: Path, what: str, error: type[Exception] = ProfileError, max_bytes: int = MAX_TEXT_BYTES
) -> bytes:
    """The bytes of the `what` at `path`, at most `max_bytes` of them; `error` otherwise."""
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise error(
                f"{path}: {size} bytes is too large for a {what} (at most {max_bytes}); "
                "is this the right file?"
            )
        return path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path} does not exist; give an existing {what}") from None
    except OSError as problem:
        raise error(
            f"{path}: cannot read the {what} ({problem.strerror or problem}). "
            "Check the path and the permissions."
        ) from None


def read_text(
    path: Path, what: str, error: type[Exception] = ProfileError, max_bytes: int = MAX_TEXT_BYTES
) -> str:
    """The UTF-8 text of the `what` at `path`, at most `max_bytes` long; `error` otherwise."""
    raw = read_bytes(path, what, error, max_bytes)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as problem:
        raise error(
            f"{path}: not UTF-8 text (byte {problem.start} is {raw[problem.start]:#04x}); "
            f"a {what} is UTF-8: save it again as UTF-8"
        ) from None
    if "\0" in text:
        raise error(f"{path}: holds NUL bytes, so it is binary, not a {what}; pick the right file")
    return text.removeprefix("\ufeff")


def check_depth(
    tree: Any, path: Path | str, what: str, error: type[Exception], limit: int = MAX_DEPTH
) -> None:
    """Raise `error` when lists and tables in `tree` nest deeper than `limit`."""
    level = [tree]
    for _ in range(limit + 1):
        level = [
            child
            for node in level
            if isinstance(node, dict | list)
            for child in (node.values() if isinstance(node, dict) else node)
        ]
        if not level:
            return
    raise error(f"{path}: nested over {limit} levels deep, unlike any {what}; pick the right file")


def parse_toml(path: Path, what: str, error: type[Exception] = ProfileError) -> dict[str, Any]:
    """The table of the TOML `what` at `path` (bounded size and depth); `error` otherwise."""
    text = read_text(path, what, error)
    try:
        data = tomllib.loads(text)
    except ValueError as problem:  # TOMLDecodeError, or an integer of more digits than Python takes
        raise error(f"{path}: cannot be read as TOML ({problem}); fix the syntax") from None
    except RecursionError:
        raise error(f"{path}: nested too deeply to be a {what}; pick the right file") from None
    check_depth(data, path, what, error)
    return data


def read_toml(
    path: Path,
    what: str = "bench profile",
    error: type[Exception] = ProfileError,
    version: int = FORMAT_VERSION,
) -> dict[str, Any]:
    """Parse a TOML file and check (and drop) its format_version."""
    data = parse_toml(path, what, error)
    found = data.pop("format_version", None)
    if found != version or isinstance(found, bool):
        raise error(
            f"{path}: format_version is {found!r}, this workbench reads {version}; "
            f"set format_version = {version} (and check the keys) or upgrade the workbench"
        )
    return data


class Section:
    """One table of a parsed tree being read: typed look-ups and a final check for unknown keys.

    `advice` ends each message about a bad value (what to do with the file).
    """

    error: type[Exception] = ProfileError
    add_table = "add the table"

    def __init__(
        self, path: Path, where: str, data: Any, advice: str = "correct the value in the profile"
    ) -> None:
        self.path, self.where, self.advice = path, where, advice
        if not isinstance(data, dict):
            raise self.error(f"{path}: {self._table_name()} must be a table, got {_found(data)}")
        self.data = data
        self._used: set[str] = set()

    def _table_name(self, key: str | None = None) -> str:
        return f"[{self._child(key) if key is not None else self.where}]"

    def _prefix(self) -> str:
        return f"[{self.where}] " if self.where else ""

    def _fail(self, key: Any, problem: str) -> Exception:
        return self.error(f"{self.path}: {self._prefix()}{key}: {problem}")

    def bad_value(self, key: Any, problem: str) -> Exception:
        return self._fail(key, f"{problem}; {self.advice}")

    def _child(self, key: Any) -> str:
        return f"{self.where}.{key}" if self.where else str(key)

    def _section(self, key: Any, data: Any) -> Section:
        return type(self)(self.path, self._child(key), data, self.advice)

    def has(self, key: str) -> bool:
        return key in self.data

    def names(self) -> list[Any]:
        """Every key of the table, each counted as used (tables keyed by name)."""
        self._used.update(self.data)
        return list(self.data)

    def table(self, key: str, default: Any = REQUIRED) -> Section:
        self._used.add(key)
        if key not in self.data:
            if default is REQUIRED:
                raise self.error(
                    f"{self.path}: {self._table_name(key)} is missing; {self.add_table}"
                )
            return self._section(key, default)
        return self._section(key, self.data[key])

    def sequence(self, key: Any, length: int | None = None, default: Any = REQUIRED) -> Section:
        """The list at `key` as a Section keyed 0, 1, ... (of `length` items when given)."""
        present, value = self._lookup(key, default)
        size = f"{length} " if length is not None else ""
        if not isinstance(value, list) or (length is not None and len(value) != length):
            raise self.bad_value(key, f"must be a list of {size}items, got {_found(value)}")
        section = self._section(key, dict(enumerate(value)))
        section._used.update(section.data)
        return section

    def _lookup(self, key: Any, default: Any) -> tuple[bool, Any]:
        """(present, value or default); a missing required key raises."""
        self._used.add(key)
        if key in self.data:
            return True, self.data[key]
        if default is REQUIRED:
            raise self._fail(key, "missing; add it")
        return False, default

    def get(self, key: Any, kind: type | tuple, default: Any = REQUIRED, check=None) -> Any:
        """The value of key, converted to kind; check(value) -> problem text or None."""
        present, value = self._lookup(key, default)
        if not present:
            return value
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = _as_float(value)
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            raise self.bad_value(key, f"must be {name}, got {_found(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.bad_value(key, f"must be finite, got {value!r}")
        problem = check(value) if check else None
        if problem:
            raise self.bad_value(key, f"{problem} (got {_found(value)})")
        return value

    def floats(self, key: Any, length: int | None = None, default: Any = REQUIRED) -> tuple:
        present, value = self._lookup(key, default)
        if not present:
            return value
        numbers = (
            [_as_float(v) for v in value if isinstance(v, int | float) and not isinstance(v, bool)]
            if isinstance(value, list)
            else []
        )
        ok = isinstance(value, list) and len(numbers) == len(value)
        if not ok or not all(map(math.isfinite, numbers)) or length not in (None, len(value)):
            size = f"{length} " if length is not None else ""
            found = _found(value)
            raise self.bad_value(key, f"must be a list of {size}numbers, all finite, got {found}")
        return tuple(numbers)

    def done(self) -> None:
        """Raise on keys nobody asked for (typos, keys of another driver)."""
        unknown = sorted(map(str, set(self.data) - self._used))
        if unknown:
            allowed = ", ".join(sorted(map(str, self._used))) or "none"
            raise self.error(
                f"{self.path}: {self._prefix()}unknown key(s) {', '.join(unknown)}; "
                f"known keys here: {allowed}; fix the spelling or remove them"
            )


def _as_float(value: int) -> float:
    """An integer as float; a huge one (beyond float's range) as inf, which checks reject."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _found(value: Any) -> str:
    """What was found, short enough for a message."""
    text = repr(value)
    shown = text if len(text) <= 60 else f"{text[:57]}..."
    return f"{type(value).__name__} {shown}" if not isinstance(value, int | float) else shown


def positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def pixels(value: int) -> str | None:
    """A sensor's or a display's side: 1..MAX_PIXELS."""
    return None if 0 < value <= MAX_PIXELS else f"must be in 1..{MAX_PIXELS}"


def non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def one_of(choices: Iterable[str]) -> Callable[[str], str | None]:
    options = tuple(choices)
    return lambda value: None if value in options else f"must be one of {', '.join(options)}"


def within(limits: tuple[float, float]) -> Callable[[float], str | None]:
    low, high = limits
    return lambda value: None if low <= value <= high else f"must be in {low:g}..{high:g}"
