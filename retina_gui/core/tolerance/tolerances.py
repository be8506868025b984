"""Mounting tolerances of a facility and their TOML file.

Each tolerance is the half-width of the uniform draw the traced twin makes of that error
(hardware.sim.facility.ErrorScales, of which these are the mounting part). Defaults are typical
of 2-inch lens tubes in rail carriers: a carrier's lens tube sits within 0.5 mm and 0.5 deg of
the rail's axis and 0.3 mm (2.5 sigma) of its stage reading, the screen within 1 deg of rotation;
each lens sits within 0.1 mm and 0.1 deg in its tube, its spacer within 0.1 mm.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

from hardware.config import read_toml
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields

TOLERANCES_FORMAT_VERSION = 1
MAX_TOLERANCE = {"mm": 10.0, "deg": 10.0}  # a tolerance past these is a typo, not a mounting


@dataclass(frozen=True)
class Tolerances:
    """Half-widths of the mounting errors (the names of [sim.errors] in a bench profile)."""

    decentre_mm: float = 0.5  # each stage carrier's lens tube, the screen and the camera
    tilt_deg: float = 0.5  # each carrier, the screen, and the camera's pointing and roll
    placement_mm: float = 0.3  # along the rail, 2.5 sigma of a normal draw
    screen_rotation_deg: float = 1.0
    element_decentre_mm: float = 0.1  # each lens in its tube
    element_tilt_deg: float = 0.1
    element_axial_mm: float = 0.1  # each lens's spacing

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def loosened(self, name: str, factor: float) -> Tolerances:
        """These tolerances with one of them `factor` times wider."""
        if name not in self.as_dict():
            raise RetinaError(f"no tolerance named {name!r}; known: {', '.join(self.as_dict())}")
        return Tolerances(**{**self.as_dict(), name: getattr(self, name) * factor})


def _problem(unit: str):
    limit = MAX_TOLERANCE[unit]

    def check(value: float) -> str | None:
        return None if 0 <= value <= limit else f"must be in [0, {limit:g}] {unit}"

    return check


def load_tolerances(path: str | Path) -> Tolerances:
    """A tolerance file: format_version = 1 and a [tolerances] table of Tolerances' names (any
    omitted keeps its default)."""
    path = Path(path)
    data = read_toml(path, "tolerance file", RetinaError, TOLERANCES_FORMAT_VERSION)
    root = Fields(path, "", data, "correct the tolerance file")
    table = root.table("tolerances")
    default = Tolerances()
    values = {
        f.name: table.get(
            f.name, float, getattr(default, f.name), _problem(f.name.rsplit("_", 1)[-1])
        )
        for f in fields(Tolerances)
    }
    table.done()
    root.done()
    return Tolerances(**values)
