"""`retina doctor`: check this machine for a bench profile and say what to fix."""

from __future__ import annotations

import argparse

from hardware.profile import ParsedProfile, parse_profile
from retina_gui.cli import add_json_flag
from retina_gui.doctor.checkup import run_doctor


def register(subparsers: argparse._SubParsersAction) -> None:
    doctor = subparsers.add_parser(
        "doctor",
        help="check this machine for a bench profile (Qt, screens, devices and their "
        "permissions, disk, clock) and say what to fix; exit 1 when a check it needs fails",
    )
    doctor.add_argument("--bench", default="sim", help="profile name or .toml path")
    add_json_flag(doctor)
    doctor.set_defaults(func=_doctor, check=_check_doctor)


def _check_doctor(args: argparse.Namespace) -> dict:
    """The profile, read and checked (no device opened)."""
    return {"parsed": parse_profile(args.bench)}


def _doctor(args: argparse.Namespace, parsed: ParsedProfile) -> dict:
    result = run_doctor(parsed)
    if not args.json:  # human text: one block per check, the fix only where there is one
        result["checks"] = {
            check["name"]: {
                "status": check["status"] + (" (needed by the profile)" if check["needed"] else ""),
                "detail": check["detail"],
                **({"fix": check["fix"]} if check["fix"] else {}),
            }
            for check in result["checks"]
        }
    return result
