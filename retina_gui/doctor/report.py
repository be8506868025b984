"""One check's result: its name, status (ok, warn, fail), what was found and the fix."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

Status = Literal["ok", "warn", "fail"]


@dataclass(frozen=True)
class Check:
    """A check's result. `needed`: the chosen bench profile needs it to pass, so a failure
    makes `retina doctor` exit 1."""

    name: str
    status: Status
    detail: str
    fix: str = ""
    needed: bool = False

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def problem(needed: bool) -> Status:
    """The status of a problem: a failure when the profile needs the check, else a warning."""
    return "fail" if needed else "warn"
