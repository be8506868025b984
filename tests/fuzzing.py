"""Mutation fuzzing of the files the workbench reads.

Strategies spoil a valid file the way disks, editors and users do (truncation, flipped bytes,
deleted or repeated lines and keys, wrong types, NaN/inf/huge/negative numbers, empty and binary
files, other encodings, deep nesting); `outcome` reads a mutant through the public reader, uses the
result once and says whether the reader held: a project error naming the file, or a sane result.
"""

from __future__ import annotations

import io
import math
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from hardware.base import HardwareError
from retina_gui.core.errors import RetinaError

PROJECT_ERRORS = (RetinaError, HardwareError)


def fuzz_settings(examples: int) -> settings:
    """Bounded, reproducible runs: `examples` mutants, the same ones every run."""
    return settings(
        max_examples=examples,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


WEIRD_NUMBERS = (
    "nan",
    "NaN",
    "inf",
    "-inf",
    "Infinity",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "1e999",
    "-1e308",
    "1e-320",
    "123456789012345678901234567890",
    "2.5",
    "-2.5",
    "65536",
    "",
    "1" + "0" * 400,  # beyond float's range
    "9" * 5000,  # more digits than Python converts to int
    "[" * 5000 + "1" + "]" * 5000,  # a recursion bomb where a number was
)
WEIRD_VALUES: tuple[Any, ...] = (
    None,
    True,
    False,
    "",
    "text",
    0,
    -1,
    1,
    2.5,
    -2.5,
    10**30,
    2**63,
    1e300,
    -1e300,
    1e-300,
    math.nan,
    math.inf,
    -math.inf,
    [],
    {},
    [1.0],
    [[1.0, 2.0], [3.0]],
    {"x": 1},
)
NUMBER = re.compile(rb"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def deep(depth: int = 200) -> Any:
    """A list nested `depth` levels deep (a recursion bomb for naive readers)."""
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


def byte_mutants(valid: bytes) -> st.SearchStrategy[bytes]:
    """Byte-level damage: cut short, flipped bytes, junk inserted, empty, random binary."""
    size = len(valid)
    index = st.integers(0, max(size - 1, 0))
    flips = st.lists(st.tuples(index, st.integers(1, 255)), min_size=1, max_size=8)

    def flip(changes: list[tuple[int, int]]) -> bytes:
        data = bytearray(valid)
        for at, mask in changes:
            data[at] ^= mask
        return bytes(data)

    return st.one_of(
        index.map(lambda n: valid[:n]),
        flips.map(flip),
        st.tuples(index, st.binary(min_size=1, max_size=64)).map(
            lambda c: valid[: c[0]] + c[1] + valid[c[0] :]
        ),
        st.tuples(index, index).map(lambda c: valid[: min(c)] + valid[max(c) :]),
        st.just(b""),
        st.binary(min_size=1, max_size=512),
    )


def text_mutants(valid: bytes) -> st.SearchStrategy[bytes]:
    """Text-level damage on top of byte_mutants: lines deleted or repeated, a number replaced by
    NaN/inf/huge/negative/zero, other encodings, a deeply nested value."""
    lines = valid.splitlines(keepends=True)
    numbers = [m.span() for m in NUMBER.finditer(valid)]
    line = st.integers(0, max(len(lines) - 1, 0))
    text = valid.decode("utf-8")

    def replace_numbers(changes: list[tuple[int, str]]) -> bytes:
        data = valid
        for at, weird in sorted(set(changes), reverse=True):
            start, end = numbers[at]
            data = data[:start] + weird.encode() + data[end:]
        return data

    strategies = [
        byte_mutants(valid),
        line.map(lambda n: b"".join(lines[:n] + lines[n + 1 :])),
        line.map(lambda n: b"".join(lines[: n + 1] + lines[n:])),
        st.sampled_from(["utf-16", "utf-32", "cp1252", "latin-1"]).map(
            lambda encoding: text.encode(encoding, errors="replace")
        ),
        st.just(text.replace("é", "\xe9").encode("latin-1", errors="replace") + b"\xe9\xff"),
        line.map(lambda n: b"".join(lines[:n]) + b"[" * 5000 + b"".join(lines[n:])),
    ]
    if numbers:
        spot = st.integers(0, len(numbers) - 1)
        strategies.append(
            st.lists(st.tuples(spot, st.sampled_from(WEIRD_NUMBERS)), min_size=1, max_size=3).map(
                replace_numbers
            )
        )
    return st.one_of(strategies)


def paths_of(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys and indices) to a value inside a JSON-like tree."""
    found = [prefix] if prefix else []
    if isinstance(tree, dict):
        for key, value in tree.items():
            found += paths_of(value, (*prefix, key))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            found += paths_of(value, (*prefix, i))
    return found


def _mutated(tree: Any, path: tuple, change: str, value: Any) -> Any:
    """A copy of `tree` with the value at `path` deleted, repeated, replaced or scaled."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    copy = dict(tree) if isinstance(tree, dict) else list(tree)
    if rest:
        copy[head] = _mutated(tree[head], rest, change, value)
        return copy
    if change == "delete":
        del copy[head]
    elif change == "repeat":
        if isinstance(copy, dict):
            copy[f"{head}_extra"] = copy[head]
        else:
            copy.insert(head, copy[head])
    elif change == "scale":
        old = copy[head]
        if isinstance(old, int | float) and not isinstance(old, bool):
            copy[head] = old * value
        else:
            copy[head] = value
    else:
        copy[head] = value
    return copy


def tree_mutants(tree: Any, dump: Callable[[Any], bytes]) -> st.SearchStrategy[bytes]:
    """Structural damage to a parsed file, written back with `dump`: a key or item deleted or
    repeated, a value replaced by one of the wrong type or range, scaled, or nested deep."""
    paths = paths_of(tree)
    path = st.sampled_from(paths)
    changes = st.one_of(
        st.tuples(path, st.just("delete"), st.none()),
        st.tuples(path, st.just("repeat"), st.none()),
        st.tuples(path, st.just("replace"), st.sampled_from(WEIRD_VALUES)),
        st.tuples(path, st.just("replace"), st.just(deep())),
        st.tuples(path, st.just("scale"), st.sampled_from([-1.0, 0.0, 1e-9, 1e9, -1e300])),
    )

    def apply(edits: list[tuple]) -> bytes:
        mutant = tree
        for where, change, value in edits:
            try:
                mutant = _mutated(mutant, where, change, value)
            except (KeyError, IndexError, TypeError):
                continue  # an earlier edit removed or replaced this path
        return dump(mutant)

    return st.lists(changes, min_size=1, max_size=3).map(apply)


def array_mutants(
    arrays: dict[str, np.ndarray], save: Callable[[dict[str, np.ndarray]], bytes]
) -> st.SearchStrategy[bytes]:
    """Damage to the arrays of a container, written back with `save`: an array deleted or added,
    of another dtype (complex, bool, object, string) or shape, emptied, or holding NaN/inf/huge/
    negative values."""
    names = st.sampled_from(sorted(arrays))
    values = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e308, -1e308, 1e-320])

    def change(edit: tuple[str, str, Any]) -> bytes:
        name, how, value = edit
        mutant = dict(arrays)
        array = np.asarray(mutant[name])
        if how == "delete":
            del mutant[name]
        elif how == "extra":
            mutant[f"{name}_extra"] = array
        elif how == "dtype" and value is object:
            mutant[name] = np.array([array], object)
        elif how == "dtype":
            try:
                mutant[name] = array.astype(value)
            except ValueError:  # text that is no number
                mutant[name] = np.zeros(array.shape, value)
        elif how == "shape":
            mutant[name] = value(array)
        else:  # a value: everywhere, or at one place
            spoiled = array.astype(float, copy=True) if array.dtype.kind in "fiub" else array
            if spoiled.size and spoiled.dtype.kind == "f":
                spoiled.flat[hash(name) % spoiled.size if how == "one" else slice(None)] = value
            mutant[name] = spoiled
        return save(mutant)

    shapes = st.sampled_from(
        [
            lambda a: a.ravel()[:0],
            lambda a: a.ravel(),
            lambda a: a[None],
            lambda a: np.asarray(a).ravel()[:1].reshape(()),
            lambda a: np.concatenate([a.ravel(), a.ravel()]),
            lambda a: np.ones((3, 3, 3)),
            lambda a: np.asarray(a).T,
        ]
    )
    dtypes = st.sampled_from([complex, bool, np.int8, np.uint8, np.float32, "U4", object])
    return st.one_of(
        st.tuples(names, st.just("delete"), st.none()).map(change),
        st.tuples(names, st.just("extra"), st.none()).map(change),
        st.tuples(names, st.just("dtype"), dtypes).map(change),
        st.tuples(names, st.just("shape"), shapes).map(change),
        st.tuples(names, st.sampled_from(["all", "one"]), values).map(change),
    )


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz archive of `arrays` (object arrays pickled, as numpy does by default)."""
    stream = io.BytesIO()
    np.savez_compressed(stream, **arrays)
    return stream.getvalue()


def saved_arrays(save: Callable[[Path], Any]) -> dict[str, np.ndarray]:
    """The arrays `save(path)` writes to an .npz file."""
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "valid.npz"
        save(path)
        with np.load(path) as archive:
            return {name: archive[name] for name in archive.files}


def outcome(
    name: str,
    data: bytes,
    read: Callable[[Path], Any],
    use: Callable[[Any], None] = lambda result: None,
) -> str:
    """How the reader took the mutant `data` written to a file `name`: 'error' (a project error
    naming the file), 'accepted' (read, sane and used), else what went wrong: 'escape: <type>',
    'unnamed: <message>' or 'insane: <assertion>'. `use` asserts the result is sane."""
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / name
        path.write_bytes(data)
        try:
            result = read(path)
        except PROJECT_ERRORS as error:
            return "error" if str(path) in str(error) else f"unnamed: {error}"
        except Exception as error:  # noqa: BLE001 - the point is to find what escapes
            return f"escape: {type(error).__name__}: {error}"
        try:
            use(result)
        except AssertionError as error:
            return f"insane: {error}"
        except PROJECT_ERRORS as error:
            return f"insane: accepted, then failed when used: {error}"
        except Exception as error:  # noqa: BLE001
            return f"escape: {type(error).__name__} when used: {error}"
    return "accepted"


def assert_held(name: str, data: bytes, read: Callable[[Path], Any], use=lambda r: None) -> None:
    """The reader refused the mutant with a project error naming the file, or accepted it sane."""
    result = outcome(name, data, read, use)
    assert result in ("error", "accepted"), result
