"""The `retina` command: headless access to the workbench, one JSON object per command."""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
from collections.abc import Sequence
from typing import Any

from hardware.base import HardwareError
from retina_gui import __version__
from retina_gui.cli.arguments import ArgumentParser, seed
from retina_gui.core.errors import RetinaError

# Each module `retina_gui/cli/<name>.py` defines `register(subparsers)`; the parser it adds sets
# `func` to a callable taking the parsed arguments and returning a JSON-serialisable dict, and
# may set `check`: a callable validating the arguments and reading the input files before any
# device opens or any computation starts, returning the keyword arguments `func` takes besides.
COMMAND_MODULES: tuple[str, ...] = (
    "optics",
    "design",
    "tolerance",
    "bench",
    "calibration",
    "radiometry",
    "campaign",
    "doctor",
)
USER_ERRORS = (RetinaError, HardwareError, OSError)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="retina", description=__doc__)
    parser.add_argument("--version", action="version", version=f"retina {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"retina_gui.cli.{name}").register(subparsers)
    return parser


def add_bench_flags(parser: argparse.ArgumentParser) -> None:
    """--bench (a profile name or .toml path) and --seed (the simulated bench's)."""
    parser.add_argument("--bench", default="sim", help="profile name or .toml path")
    parser.add_argument("--seed", type=seed, default=None, help="simulated bench seed")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def add_other_bench_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--allow-other-bench",
        action="store_true",
        help="use a calibration made with another camera or display (refused otherwise)",
    )


def warn(command: str, warnings: Sequence[str]) -> None:
    """Each warning on stderr, where a script's log keeps it beside the JSON on stdout."""
    for warning in warnings:
        print(f"retina {command}: warning: {warning}", file=sys.stderr)


def _human(value: Any) -> str:
    """A value as a person reads it: floats to 6 significant digits, in lists too."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_human(v) for v in value) + "]"
    return str(value)


def _print_human(result: dict, indent: str = "") -> None:
    for key, value in result.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_human(value, indent + "  ")
        else:
            print(f"{indent}{key}: {_human(value)}")


def _fail(args: argparse.Namespace, message: object) -> int:
    """The message on one line of stderr; exit code 2."""
    command = " ".join(filter(None, (args.command, getattr(args, "action", None))))
    line = re.sub(r"\s*\n\s*", "; ", str(message).strip())
    print(f"retina {command}: {line}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args, unknown = build_parser().parse_known_args(argv)
    except SystemExit as stop:  # --help, or a bad argument already reported on one line
        return stop.code
    if unknown:  # named after the command, not the bare `retina`
        return _fail(args, f"unrecognized arguments: {' '.join(unknown)} (see --help)")
    check = getattr(args, "check", None)
    try:
        inputs = check(args) if check else {}
    except USER_ERRORS as error:
        return _fail(args, error)
    except Exception as error:  # a reader's own error on a file the user gave
        return _fail(args, f"the arguments could not be checked ({type(error).__name__}: {error})")
    try:
        result = args.func(args, **inputs)
    except USER_ERRORS as error:
        return _fail(args, error)
    if getattr(args, "json", False):
        print(json.dumps(result))
    else:
        _print_human(result)
    return 1 if result.get("ok") is False else 0  # a check that failed (a self-test, say)
