"""The one way the core reads its files: bounded UTF-8 JSON checked by Fields, arrays by
check_array, .npz archives by read_npz.

Every failure is a RetinaError naming the file, the key or array, what was found and what is
expected. Sizes are bounded before anything is parsed or allocated; pickles are never loaded.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from hardware.config import MAX_DEPTH, MAX_TEXT_BYTES, REQUIRED, Section, check_depth, read_text
from retina_gui.core.errors import RetinaError

MAX_LOG_BYTES = 2**28  # a session log of a long day is a few MB
MAX_NPZ_BYTES = 2**30  # uncompressed; a feasibility map of 2000 x 2000 points is ~50 MB
MAX_NPZ_ARRAYS = 1000  # a workbench archive holds a few dozen
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"')
_DEPTH_STEP = np.zeros(256, np.int8)
_DEPTH_STEP[[ord("["), ord("{")]] = 1
_DEPTH_STEP[[ord("]"), ord("}")]] = -1


class Fields(Section):
    """A JSON object being read (Section's checks, RetinaError, keys named 'a.b[2]')."""

    error = RetinaError
    add_table = "add it"

    def __init__(self, path: Path, where: str, data: Any, advice: str = "re-create the file"):
        super().__init__(path, where, data, advice)

    def _table_name(self, key: Any = None) -> str:
        return f"'{self._child(key) if key is not None else self.where or 'the document'}'"

    def _prefix(self) -> str:
        return ""

    def _fail(self, key: Any, problem: str) -> RetinaError:
        return RetinaError(f"{self.path}: '{self._child(key)}': {problem}")

    def _child(self, key: Any) -> str:
        if isinstance(key, int) and not isinstance(key, bool):
            return f"{self.where}[{key}]"
        return f"{self.where}.{key}" if self.where else str(key)

    def done(self) -> None:
        unknown = sorted(map(str, set(self.data) - self._used))
        if unknown:
            known = ", ".join(sorted(map(str, self._used))) or "none"
            raise RetinaError(
                f"{self.path}: {self._table_name()} has unknown key(s) {', '.join(unknown)}; "
                f"known keys there: {known}; fix the spelling or remove them"
            )

    def array(self, key: Any, shape: Sequence[int | None], **checks: Any) -> np.ndarray:
        """The list at `key` as a float array of `shape` (None: any length), see check_array."""
        _, value = self._lookup(key, REQUIRED)
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            expected = " x ".join("n" if n is None else str(n) for n in shape)
            raise self.bad_value(key, f"must be a {expected} array of numbers") from None
        checks.setdefault("advice", self.advice)
        return check_array(self.path, self._child(key), array, shape=shape, **checks)


def json_depth(text: str) -> int:
    """How deep the brackets of a JSON text nest (strings skipped), without parsing it."""
    skeleton = np.frombuffer(_STRINGS.sub("", text).encode("utf-8"), np.uint8)
    return int(np.cumsum(_DEPTH_STEP[skeleton], dtype=np.int64).max(initial=0))


def parse_json(text: str, where: str, what: str, max_depth: int = MAX_DEPTH) -> Any:
    """The JSON value of `text` (from `where`: the file, or its line), refused when nested
    deeper than `max_depth`."""
    if json_depth(text) > max_depth:
        raise RetinaError(f"{where}: nested deeper than {max_depth} levels, unlike any {what}")
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise RetinaError(
            f"{where}: not a {what}: invalid JSON at line {error.lineno} column {error.colno} "
            f"({error.msg})"
        ) from None
    except ValueError as error:  # an integer with more digits than Python converts
        raise RetinaError(f"{where}: not a {what}: {error}") from None
    check_depth(value, where, what, RetinaError, max_depth)
    return value


def read_json(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES) -> Any:
    """The JSON value in the `what` at `path`: UTF-8, bounded in size and depth."""
    path = Path(path)
    return parse_json(read_text(path, what, RetinaError, max_bytes), str(path), what)


def read_json_lines(path: str | Path, what: str, max_bytes: int = MAX_LOG_BYTES) -> list[Any]:
    """The values of a JSON Lines `what` (one per non-blank line). A last line that lacks its
    newline and is no JSON was cut short by a crash while it was written: it is left out."""
    path = Path(path)
    text = read_text(path, what, RetinaError, max_bytes)
    lines = text.split("\n")
    values = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            values.append(parse_json(line, f"{path}, line {number}", what))
        except RetinaError:
            if number < len(lines):
                raise
    return values


def is_number(value: Any, minimum: float = -math.inf, positive: bool = False) -> bool:
    """Whether a parsed JSON value is a finite number (not a bool), >= minimum, > 0 if asked."""
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value >= minimum
        and (value > 0 or not positive)
    )


def check_array(
    path: str | Path,
    name: str,
    array: np.ndarray,
    kinds: str = "f",
    shape: Sequence[int | None] | None = None,
    finite: bool = True,
    minimum: float | None = None,
    positive: bool = False,
    advice: str = "re-create the file",
) -> np.ndarray:
    """`array` when its dtype kind is in `kinds` ('f' float, 'i'/'u' integer, 'b' bool), its
    shape matches `shape` (None: any size) and its values are finite, >= minimum, > 0 as asked;
    a RetinaError naming `path`, the array, what it holds and what it should otherwise."""
    array = np.asarray(array)

    def fail(problem: str) -> RetinaError:
        return RetinaError(f"{path}: {name!r} {problem}; {advice}")

    if array.dtype.kind not in kinds:
        expected = " or ".join(
            {"f": "float", "i": "integer", "u": "unsigned", "b": "bool", "U": "text"}[k]
            for k in kinds
        )
        raise fail(f"holds {array.dtype} values, expected {expected}")
    if shape is not None and (
        array.ndim != len(shape)
        or any(n not in (None, m) for n, m in zip(shape, array.shape, strict=True))
    ):
        expected = " x ".join("n" if n is None else str(n) for n in shape) or "a scalar"
        raise fail(f"has shape {array.shape}, expected {expected}")
    if array.dtype.kind == "f" and finite and not np.all(np.isfinite(array)):
        raise fail("holds NaN or infinite values, expected finite numbers")
    if minimum is not None and array.size and not np.all(array >= minimum):
        raise fail(f"holds {array.min().item()!r}, expected values >= {minimum:g}")
    if positive and array.size and not np.all(array > 0):
        raise fail(f"holds {array.min().item()!r}, expected values > 0")
    return array


def scalar(path: str | Path, name: str, array: np.ndarray, kinds: str = "f", **checks) -> Any:
    """The Python number of a 0-d array (see check_array for `checks`)."""
    return check_array(path, name, array, kinds, shape=(), **checks).item()


def read_npz(path: str | Path, what: str, max_bytes: int = MAX_NPZ_BYTES) -> dict[str, np.ndarray]:
    """Every array of the .npz `what` at `path`, read defensively: a foreign, truncated or corrupt
    archive, an object array (a pickle) or one larger than `max_bytes` is a RetinaError."""
    path = Path(path)
    redo = "re-create it"
    try:
        if path.stat().st_size > max_bytes:
            raise RetinaError(
                f"{path}: larger than any {what} ({max_bytes} bytes); pick the right file"
            )
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            total = sum(member.file_size for member in members)
            if len(members) > MAX_NPZ_ARRAYS or total > max_bytes:
                raise RetinaError(
                    f"{path}: {len(members)} arrays of {total} bytes, more than any {what} "
                    f"(at most {MAX_NPZ_ARRAYS} arrays, {max_bytes} bytes); pick the right file"
                )
            arrays: dict[str, np.ndarray] = {}
            for member in members:
                name = member.filename.removesuffix(".npy")
                if name == member.filename or name in arrays:
                    raise RetinaError(
                        f"{path}: member {member.filename!r} is not an array of a {what}"
                    )
                with archive.open(member) as stream:
                    arrays[name] = _read_member(stream, member.file_size, path, name)
    except FileNotFoundError:
        raise RetinaError(f"{path} does not exist; give an existing {what}") from None
    except IsADirectoryError:
        raise RetinaError(f"{path} is a directory, not a {what} (.npz file)") from None
    except zipfile.BadZipFile as error:
        raise RetinaError(
            f"{path} is not a {what} (.npz file) or is cut short ({error}); {redo}"
        ) from None
    except (zlib.error, EOFError, NotImplementedError, RuntimeError) as error:
        # corrupt compressed data, a compression or encryption numpy never writes
        raise RetinaError(f"{path}: corrupt {what} ({error}); {redo}") from None
    except OSError as error:
        raise RetinaError(f"{path}: cannot read the {what} ({error.strerror or error})") from None
    return arrays


def _read_member(stream: BinaryIO, size: int, path: Path, name: str) -> np.ndarray:
    """One .npy member: header checked (no objects, no more data than the member holds)."""
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except (ValueError, SyntaxError) as error:
        raise RetinaError(
            f"{path}: array {name!r} has a broken header ({error}); re-create it"
        ) from None
    if dtype.hasobject:
        raise RetinaError(
            f"{path}: array {name!r} holds Python objects, which the workbench never loads "
            "(a pickle could run code); re-create the file with the workbench"
        )
    count = math.prod(shape)
    if count * dtype.itemsize > size:
        raise RetinaError(
            f"{path}: array {name!r} is cut short (its header claims {shape}); re-create it"
        )
    raw = stream.read(count * dtype.itemsize)
    if len(raw) != count * dtype.itemsize:
        raise RetinaError(f"{path}: array {name!r} is cut short; re-create it")
    return np.frombuffer(bytearray(raw), dtype).reshape(shape, order="F" if fortran else "C")
