"""The commercial lens catalogue: bundled vendor prescriptions plus any .zmx/.zmf a user adds.

resources/lenses/*.json hold {"format_version": 1, "lenses": {part: entry}} where an entry gives
the vendor's nominal EFL, its description, provenance, glass catalogue order, surfaces as
[radius_mm (null: flat), thickness_mm, material ("" air), semi_diameter_mm] rows (the mechanical
semi-diameter) and, where the vendor publishes one, "clear_aperture_mm" (a diameter). A part
without it transmits inside prescription.DEFAULT_CLEAR_FRACTION of its diameter; none of the
bundled Thorlabs data (whose Zemax files give only mechanical diameters) has one.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from retina_gui.core.design.glass import RESOURCES, find_glass
from retina_gui.core.design.prescription import Lens, LensSurface
from retina_gui.core.design.zemax import read_zmf, read_zmx
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields, read_json

CATALOG_FORMAT_VERSION = 1
LENS_DIR = RESOURCES / "lenses"


def lens_to_entry(lens: Lens, efl_mm: float) -> dict:
    """The JSON entry of `lens` (radii rounded to the vendor's 1e-6 mm)."""
    clear = {} if lens.clear_aperture_mm is None else {"clear_aperture_mm": lens.clear_aperture_mm}
    return {
        "efl_mm": round(efl_mm, 6),
        "description": lens.description,
        "provenance": lens.provenance,
        "glass_vendors": list(lens.glass_vendors),
        "surfaces": [
            [
                round(s.radius_mm, 6) if math.isfinite(s.radius_mm) else None,
                round(s.thickness_mm, 6),
                s.material,
                round(s.semi_diameter_mm, 6),
            ]
            for s in lens.surfaces
        ],
        **clear,
    }


def lens_from_entry(part: str, entry: Fields) -> tuple[Lens, float]:
    """The lens of a catalogue entry (its glasses known, its geometry sane) and its nominal EFL."""
    vendors = entry.sequence("glass_vendors", default=[])
    glass_vendors = tuple(vendors.get(i, str) for i in vendors.names())
    rows = entry.sequence("surfaces")
    surfaces = []
    for i in rows.names():
        row = rows.sequence(i, 4)
        radius = math.inf if row.data[0] is None else row.get(0, float)
        material = row.get(2, str)
        if material.strip():
            try:
                find_glass(material, glass_vendors)
            except RetinaError as error:
                raise row.bad_value(2, str(error)) from None
        surfaces.append(LensSurface(radius, row.get(1, float), material, row.get(3, float)))
    try:
        lens = Lens(
            part=part,
            surfaces=tuple(surfaces),
            description=entry.get("description", str, ""),
            provenance=entry.get("provenance", str),
            glass_vendors=glass_vendors,
            clear_aperture_mm=entry.get("clear_aperture_mm", float, None),
        )
    except RetinaError as error:
        raise entry.bad_value("surfaces", str(error)) from None
    efl = entry.get("efl_mm", float, check=lambda f: None if f != 0 else "must be non-zero")
    entry.done()
    return lens, efl


def _natural_key(part: str) -> list[tuple[int, int | str]]:
    return [(0, int(t)) if t.isdigit() else (1, t) for t in re.split(r"(\d+)", part)]


@dataclass(frozen=True)
class LensCatalog:
    """Lenses by vendor part number, with the vendor's nominal focal lengths."""

    lenses: Mapping[str, Lens]
    nominal_efl_mm: Mapping[str, float]

    def get(self, part: str) -> Lens:
        """The lens `part`; a trailing ':R' (reversed) mounts it the other way round."""
        name, _, orientation = part.strip().partition(":")
        lens = self.lenses.get(name)
        if lens is None:
            close = difflib.get_close_matches(name, list(self.lenses), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise RetinaError(
                f"unknown lens {name!r}: not in the lens catalogue{hint} (add a vendor .zmx/.zmf "
                "file to use another lens)"
            )
        if orientation.upper() in ("", "F"):
            return lens
        if orientation.upper() == "R":
            return lens.flipped()
        raise RetinaError(f"lens {part!r}: orientation must be ':F' (as sold) or ':R' (reversed)")

    def parts(self, prefix: str = "") -> list[str]:
        """Part numbers starting with `prefix`, numbers in them in numeric order (AC508-500-A
        before AC508-1000-A)."""
        return sorted((p for p in self.lenses if p.startswith(prefix)), key=_natural_key)

    def full_apertures(self) -> LensCatalog:
        """The same lenses transmitting to their mechanical edges (no clear aperture)."""
        lenses = {part: lens.full_aperture() for part, lens in self.lenses.items()}
        return LensCatalog(lenses, self.nominal_efl_mm)

    def merged(self, other: LensCatalog) -> LensCatalog:
        return LensCatalog(
            {**self.lenses, **other.lenses}, {**self.nominal_efl_mm, **other.nominal_efl_mm}
        )


def read_catalog_json(path: Path) -> LensCatalog:
    """A catalogue JSON file (format above)."""
    path = Path(path)
    root = Fields(path, "", read_json(path, "lens catalogue"), "correct the lens catalogue")
    version = root.get("format_version", int)
    if version != CATALOG_FORMAT_VERSION:
        raise RetinaError(
            f"lens catalogue {path}: format_version must be {CATALOG_FORMAT_VERSION}, got "
            f"{version!r}; open it with a matching workbench version"
        )
    root.get("source", str, "")
    entries = root.table("lenses", {})
    root.done()
    read = {part: lens_from_entry(part, entries.table(part)) for part in entries.names()}
    return LensCatalog(
        {part: lens for part, (lens, _) in read.items()},
        {part: efl for part, (_, efl) in read.items()},
    )


def read_lens_files(paths: Iterable[str | Path]) -> LensCatalog:
    """Lenses from vendor files: .zmx (one lens), .zmf (a catalogue) or our catalogue .json."""
    catalog = LensCatalog({}, {})
    for path in map(Path, paths):
        suffix = path.suffix.lower()
        if suffix == ".zmx":
            lens = read_zmx(path)
            catalog = catalog.merged(LensCatalog({lens.part: lens}, {lens.part: math.nan}))
        elif suffix == ".zmf":
            lenses = read_zmf(path)
            catalog = catalog.merged(LensCatalog(lenses, dict.fromkeys(lenses, math.nan)))
        elif suffix == ".json":
            catalog = catalog.merged(read_catalog_json(path))
        else:
            raise RetinaError(f"{path}: lens files must be .zmx, .zmf or catalogue .json")
    return catalog


@cache
def bundled_catalog() -> LensCatalog:
    """Every lens shipped in resources/lenses."""
    files = sorted(LENS_DIR.glob("*.json"))
    if not files:
        raise RetinaError(f"no lens catalogue in {LENS_DIR}: reinstall the workbench's resources")
    return read_lens_files(files)


def load_catalog(extra_files: Iterable[str | Path] = ()) -> LensCatalog:
    """The bundled catalogue plus the lenses of `extra_files` (which win on equal part numbers)."""
    extra = list(extra_files)
    return bundled_catalog().merged(read_lens_files(extra)) if extra else bundled_catalog()
