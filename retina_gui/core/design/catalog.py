"""The commercial lens catalogue: bundled vendor prescriptions plus any .zmx/.zmf a user adds.

resources/lenses/*.json hold {"format_version": 1, "lenses": {part: entry}} where an entry gives
the vendor's nominal EFL, its description, provenance, glass catalogue order and surfaces as
[radius_mm (null: flat), thickness_mm, material ("" air), semi_diameter_mm] rows.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from retina_gui.core.design.glass import RESOURCES
from retina_gui.core.design.prescription import Lens, LensSurface
from retina_gui.core.design.zemax import read_zmf, read_zmx
from retina_gui.core.errors import RetinaError

CATALOG_FORMAT_VERSION = 1
LENS_DIR = RESOURCES / "lenses"


def lens_to_entry(lens: Lens, efl_mm: float) -> dict:
    """The JSON entry of `lens` (radii rounded to the vendor's 1e-6 mm)."""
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
    }


def lens_from_entry(part: str, entry: Mapping, source: str) -> Lens:
    try:
        surfaces = tuple(
            LensSurface(math.inf if r is None else float(r), float(t), str(m), float(sd))
            for r, t, m, sd in entry["surfaces"]
        )
        return Lens(
            part=part,
            surfaces=surfaces,
            description=str(entry.get("description", "")),
            provenance=str(entry["provenance"]),
            glass_vendors=tuple(entry.get("glass_vendors", ())),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise RetinaError(
            f"{source}: lens {part} is malformed ({error!r}); an entry needs 'provenance' and "
            "'surfaces' rows [radius_mm or null, thickness_mm, material, semi_diameter_mm]"
        ) from None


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

    def merged(self, other: LensCatalog) -> LensCatalog:
        return LensCatalog(
            {**self.lenses, **other.lenses}, {**self.nominal_efl_mm, **other.nominal_efl_mm}
        )


def read_catalog_json(path: Path) -> LensCatalog:
    """A catalogue JSON file (format above)."""
    try:
        document = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise RetinaError(f"cannot read lens catalogue {path}: {error}") from None
    if not isinstance(document, dict) or document.get("format_version") != CATALOG_FORMAT_VERSION:
        raise RetinaError(
            f"lens catalogue {path}: format_version must be {CATALOG_FORMAT_VERSION}, got "
            f"{document.get('format_version') if isinstance(document, dict) else document!r}"
        )
    entries = document.get("lenses", {})
    lenses = {part: lens_from_entry(part, entry, str(path)) for part, entry in entries.items()}
    return LensCatalog(lenses, {p: float(e.get("efl_mm", math.nan)) for p, e in entries.items()})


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
