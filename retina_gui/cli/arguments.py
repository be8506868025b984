"""Argument types and path checks of the `retina` commands.

A type turns one command-line word into a value or refuses it; argparse then reports
`retina <command>: argument --option: <why>` on one line and exits with code 2. Files to read
and paths to write are checked by each command's `check` step (inputs first, then outputs),
which runs before any device opens or any computation starts. An output is written at exactly
the path given, and its name must end in the suffix of the format written there.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from retina_gui.core.errors import RetinaError

MAX_LENGTH_MM = 1e5  # no facility is 100 m long: a longer length is a typo (and overflows)
MAX_SEED = 2**63 - 1
MAX_NAME_CHARS = 100
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")
_SCHEDULER = re.compile(
    r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9a-fA-F:.]+\]|[\w.-]+):(?P<port>\d+)"
)


class ArgumentParser(argparse.ArgumentParser):
    """A parser whose errors are one line on stderr, `retina <command>: <message>`, exit 2."""

    def error(self, message: str) -> NoReturn:
        missing = re.fullmatch(r"argument (\S+?)(?:/\S+)?: expected one argument", message)
        if missing:  # argparse reads "-inf" or "-5e3" as an option, not as a value
            message += f" (write a value that starts with '-' as {missing[1]}=VALUE)"
        self.exit(2, f"{self.prog}: {message}\n")


def _refuse(what: str, needs: str, text: str) -> NoReturn:
    raise argparse.ArgumentTypeError(f"{what} must be {needs}, got {text!r}")


def _span(low: float, high: float, open_low: bool, open_high: bool, unit: str) -> str:
    unit = f" {unit}" if unit else ""
    if open_low and open_high:
        return f"a number strictly between {low:g} and {high:g}{unit}"
    if low == 0 and open_low:
        return "a finite positive number" + (
            f" of at most {high:g}{unit}" if high < math.inf else ""
        )
    if high == math.inf:
        return f"a finite number {'>' if open_low else '>='} {low:g}{unit}"
    return f"a number from {low:g} to {high:g}{unit}"


def real(
    what: str,
    low: float = 0.0,
    high: float = MAX_LENGTH_MM,
    *,
    open_low: bool = True,
    open_high: bool = False,
    unit: str = "mm",
) -> Callable[[str], float]:
    """A finite float from `low` to `high`, each end excluded when open; by default a length in
    mm, positive and at most MAX_LENGTH_MM."""
    needs = _span(low, high, open_low, open_high, unit)

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        above = value > low if open_low else value >= low
        below = value < high if open_high else value <= high
        if not (math.isfinite(value) and above and below):
            _refuse(what, needs, text)
        return value

    return parse


def angle(what: str) -> Callable[[str], float]:
    """A full-cone angle in degrees, strictly between 0 and 180."""
    return real(what, 0.0, 180.0, open_high=True, unit="degrees")


# f/0.5 is the limit of a lens in air; no camera objective is slower than f/100
f_number = real("camera f-number", 0.5, 100.0, open_low=False, unit="")


def integer(what: str, low: int, high: int, why: str = "") -> Callable[[str], int]:
    """An integer from `low` to `high`; `why` says where the bounds come from."""
    needs = f"an integer from {low} to {high}" + (f" ({why})" if why else "")

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            _refuse(what, needs, text)
        if not low <= value <= high:
            _refuse(what, needs, text)
        return value

    return parse


def seed(text: str) -> int:
    """A random seed: a non-negative integer (at most 2**63 - 1)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_SEED:
        _refuse("a seed", "a non-negative integer (at most 2**63 - 1)", text)
    return value


def numbers(
    what: str, element: Callable[[str], float], max_count: int
) -> Callable[[str], tuple[float, ...]]:
    """Comma-separated values, each read by `element`: at least one, at most `max_count`."""

    def parse(text: str) -> tuple[float, ...]:
        items = [item.strip() for item in text.split(",") if item.strip()]
        if not 1 <= len(items) <= max_count:
            _refuse(what, f"1 to {max_count} comma-separated numbers", text)
        return tuple(element(item) for item in items)

    return parse


def count_range(what: str, low: int, high: int) -> Callable[[str], tuple[int, int]]:
    """`N` or `N-M`, with low <= N <= M <= high."""

    def parse(text: str) -> tuple[int, int]:
        found = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", text)
        pair = (int(found[1]), int(found[2] or found[1])) if found else (0, -1)
        if not low <= pair[0] <= pair[1] <= high:
            _refuse(what, f"N or N-M with {low} <= N <= M <= {high}", text)
        return pair

    return parse


def pathname(text: str) -> Path:
    """A file or directory name (its existence is the command's check)."""
    if not text.strip():
        _refuse("the path", "a file or directory name", text)
    return Path(text)


def name(text: str) -> str:
    """A name written into a file: printable, on one line, not blank."""
    if not (text.strip() and text.isprintable() and len(text) <= MAX_NAME_CHARS):
        _refuse("a name", f"1 to {MAX_NAME_CHARS} printable characters on one line", text)
    return text


def scheduler_host_port(address: str) -> tuple[str, int]:
    """The host and port of a Dask scheduler address `[tcp://]HOST:PORT`; ValueError if it is
    not one."""
    found = _SCHEDULER.fullmatch(address)
    if not found or (found["scheme"] or "tcp") not in SCHEDULER_SCHEMES:
        raise ValueError(address)
    port = int(found["port"])
    if not 0 < port < 65536:
        raise ValueError(address)
    return found["host"].strip("[]"), port


def scheduler_address(text: str) -> str:
    """A Dask scheduler address, `tcp://HOST:PORT`."""
    try:
        scheduler_host_port(text)
    except ValueError:
        _refuse("a Dask scheduler address", "tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)", text)
    return text


def readable_file(file: Path, option: str) -> Path:
    """`file` exists, is a file and can be opened for reading."""
    if not file.exists():
        raise RetinaError(f"{option} {file}: no such file")
    if not file.is_file():
        raise RetinaError(f"{option} {file} is not a file: give the file's path")
    try:
        with file.open("rb"):
            pass
    except OSError as error:
        raise RetinaError(f"{option} {file} cannot be read ({error.strerror})") from None
    return file


def writable_file(file: Path, option: str, suffixes: Sequence[str]) -> Path:
    """`file` can be written (whole, replacing any file there) and ends in one of `suffixes`."""
    if file.suffix.lower() not in suffixes:
        raise RetinaError(
            f"{option} {file}: the name must end in {' or '.join(suffixes)} (the file is "
            "written at exactly the path given)"
        )
    if file.is_dir():
        raise RetinaError(f"{option} {file} is a directory: give the name of a file to write")
    if file.exists() and not file.is_file():
        raise RetinaError(f"{option} {file} is not a regular file: give another name")
    _probe(file.parent, option, file)
    return file


def writable_directory(directory: Path, option: str) -> Path:
    """`directory` is a directory, or can be made, and files can be written in it."""
    if directory.exists() and not directory.is_dir():
        raise RetinaError(f"{option} {directory} is a file, not a directory: give a directory")
    _probe(directory, option, directory)
    return directory


def _probe(directory: Path, option: str, target: Path) -> None:
    """Create and remove a file in `directory`'s nearest existing ancestor."""
    existing = directory.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise RetinaError(f"{option} {target}: {existing} is a file, not a directory")
    try:
        handle, probe = tempfile.mkstemp(prefix=".retina-probe-", dir=existing)
    except OSError as error:
        raise RetinaError(
            f"{option} {target}: nothing can be written in {existing} ({error.strerror}); "
            "choose another place"
        ) from None
    os.close(handle)
    os.unlink(probe)
