"""Glass dispersion from vendor catalogues (Zemax AGF formulas) and the bundled glass catalogue.

The bundled catalogue (resources/glass/glasses.json) holds, per vendor, each glass's dispersion
formula number and coefficients as the vendor's AGF file gives them, with the file's provenance.
Wavelengths are in micrometres inside the formulas, nanometres at the interface. Indices are
relative to air, as vendors publish them; the tracer treats air as n = 1.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.config import read_bytes
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields, read_json

GLASS_FORMAT_VERSION = 1
RESOURCES = Path(__file__).resolve().parents[3] / "resources"
GLASS_FILE = RESOURCES / "glass" / "glasses.json"
# Search order when a prescription names a glass without its vendor.
VENDOR_ORDER = ("SCHOTT", "OHARA", "HIKARI", "CDGM", "HOYA", "SUMITA")
AIR_NAMES = frozenset({"", "AIR"})


def _schott(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 = a0 + a1 l^2 + a2 l^-2 + a3 l^-4 + a4 l^-6 + a5 l^-8 (10 adds a6 l^-10, a7 l^-12)
    powers = np.array([0, 1, -1, -2, -3, -4, -5, -6][: len(c)], dtype=float)
    return np.sqrt(np.sum(c * lam2[..., None] ** powers, axis=-1))


def _sellmeier(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 - 1 = sum K_i l^2 / (l^2 - L_i), coefficients K1 L1 K2 L2 ...
    k, big_l = c[0::2], c[1::2]
    return np.sqrt(1 + np.sum(k * lam2[..., None] / (lam2[..., None] - big_l), axis=-1))


def _sellmeier2(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 - 1 = A + B1 l^2 / (l^2 - l1^2) + B2 / (l^2 - l2^2)
    a, b1, l1, b2, l2 = c[:5]
    return np.sqrt(1 + a + b1 * lam2 / (lam2 - l1**2) + b2 / (lam2 - l2**2))


def _herzberger(lam2: NDArray, c: NDArray) -> NDArray:
    big_l = 1 / (lam2 - 0.028)
    return c[0] + c[1] * big_l + c[2] * big_l**2 + c[3] * lam2 + c[4] * lam2**2 + c[5] * lam2**3


def _conrady(lam2: NDArray, c: NDArray) -> NDArray:
    lam = np.sqrt(lam2)
    return c[0] + c[1] / lam + c[2] / lam**3.5


def _sellmeier4(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 = A + B l^2 / (l^2 - C) + D l^2 / (l^2 - E)
    return np.sqrt(c[0] + c[1] * lam2 / (lam2 - c[2]) + c[3] * lam2 / (lam2 - c[4]))


def _extended2(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 = a0 + a1 l^2 + a2 l^-2 + a3 l^-4 + a4 l^-6 + a5 l^-8 + a6 l^4 + a7 l^6
    powers = np.array([0, 1, -1, -2, -3, -4, 2, 3], dtype=float)
    return np.sqrt(np.sum(c[:8] * lam2[..., None] ** powers, axis=-1))


def _extended3(lam2: NDArray, c: NDArray) -> NDArray:
    # n^2 = a0 + a1 l^2 + a2 l^4 + a3 l^-2 + a4 l^-4 + a5 l^-6 + a6 l^-8 + a7 l^-10 + a8 l^-12
    powers = np.array([0, 1, 2, -1, -2, -3, -4, -5, -6], dtype=float)
    return np.sqrt(np.sum(c[:9] * lam2[..., None] ** powers, axis=-1))


# Zemax AGF formula numbers -> (name, function, number of coefficients used)
FORMULAS = {
    1: ("Schott", _schott, 6),
    2: ("Sellmeier 1", _sellmeier, 6),
    3: ("Herzberger", _herzberger, 6),
    4: ("Sellmeier 2", _sellmeier2, 5),
    5: ("Conrady", _conrady, 3),
    6: ("Sellmeier 3", _sellmeier, 8),
    9: ("Sellmeier 4", _sellmeier4, 5),
    10: ("Extended", _schott, 8),
    11: ("Sellmeier 5", _sellmeier, 10),
    12: ("Extended 2", _extended2, 8),
    13: ("Extended 3", _extended3, 9),
}


@dataclass(frozen=True)
class Glass:
    """One catalogue glass: its AGF dispersion formula and validity range."""

    name: str
    vendor: str
    formula: int
    coefficients: tuple[float, ...]
    nd: float
    vd: float
    min_wavelength_nm: float
    max_wavelength_nm: float

    def index(self, wavelength_nm: ArrayLike) -> NDArray[np.float64]:
        """Refractive index (relative to air) at `wavelength_nm`."""
        lam = np.asarray(wavelength_nm, dtype=float)
        if np.any(lam < self.min_wavelength_nm - 1e-6) or np.any(
            lam > self.max_wavelength_nm + 1e-6
        ):
            raise RetinaError(
                f"glass {self.vendor}:{self.name} is catalogued for {self.min_wavelength_nm:g}-"
                f"{self.max_wavelength_nm:g} nm, not {wavelength_nm!r} nm: use wavelengths inside "
                "that range or another glass"
            )
        _, function, count = FORMULAS[self.formula]
        lam2 = (lam / 1000.0) ** 2
        return np.asarray(function(lam2, np.asarray(self.coefficients[:count], dtype=float)))


def parse_agf(text: str, vendor: str, source: str) -> dict[str, Glass]:
    """Glasses of a Zemax AGF catalogue text (NM, CD and LD records)."""
    glasses: dict[str, Glass] = {}
    current: dict | None = None

    def finish() -> None:
        if current is None:
            return
        if "coefficients" not in current:
            raise RetinaError(f"{source}: glass {current['name']} has no CD line (coefficients)")
        glasses[current["name"]] = Glass(vendor=vendor, **current)

    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        try:
            if fields[0] == "NM":
                finish()
                formula = int(float(fields[2]))
                if formula not in FORMULAS:
                    raise RetinaError(
                        f"{source}, line {number}: glass {fields[1]} uses dispersion formula "
                        f"{formula}, which the workbench does not implement "
                        f"(known: {sorted(FORMULAS)})"
                    )
                current = {
                    "name": fields[1],
                    "formula": formula,
                    "nd": float(fields[4]),
                    "vd": float(fields[5]),
                    "min_wavelength_nm": 0.0,
                    "max_wavelength_nm": 1e9,
                }
            elif fields[0] == "CD" and current is not None:
                current["coefficients"] = tuple(float(v) for v in fields[1:])
            elif fields[0] == "LD" and current is not None:
                current["min_wavelength_nm"] = float(fields[1]) * 1000
                current["max_wavelength_nm"] = float(fields[2]) * 1000
        except RetinaError:
            raise
        except (IndexError, ValueError) as error:
            raise RetinaError(
                f"{source}, line {number}: malformed {fields[0]} record ({error}); an AGF "
                "catalogue needs 'NM name formula MIL nd vd ...', 'CD c0 c1 ...', 'LD min max'"
            ) from None
    finish()
    if not glasses:
        raise RetinaError(f"{source}: no glass found (no NM record); is this a Zemax AGF file?")
    return glasses


def read_text(path: Path, what: str = "vendor file") -> str:
    """Text of a vendor file, UTF-16 when it starts with a byte-order mark, else Latin-1."""
    raw = read_bytes(Path(path), what, RetinaError)
    if raw[:2] not in (b"\xff\xfe", b"\xfe\xff"):
        return raw.decode("latin-1")
    try:
        return raw.decode("utf-16")
    except UnicodeDecodeError as error:
        raise RetinaError(
            f"{path}: starts as UTF-16 text but byte {error.start} breaks it; save the {what} "
            "again (UTF-16 or ANSI)"
        ) from None


def read_agf(path: Path, vendor: str | None = None) -> dict[str, Glass]:
    """Glasses of an AGF file; the vendor defaults to the file's stem in capitals."""
    path = Path(path)
    return parse_agf(read_text(path), vendor or path.stem.upper(), str(path))


def glasses_to_json(glasses: Iterable[Glass], provenance: dict[str, str]) -> dict:
    """The bundled-catalogue JSON document of `glasses` (vendor -> provenance text)."""
    vendors: dict[str, dict] = {}
    for glass in glasses:
        entry = vendors.setdefault(
            glass.vendor, {"provenance": provenance.get(glass.vendor, ""), "glasses": {}}
        )
        entry["glasses"][glass.name] = [
            glass.formula,
            list(glass.coefficients),
            glass.nd,
            glass.vd,
            glass.min_wavelength_nm,
            glass.max_wavelength_nm,
        ]
    return {"format_version": GLASS_FORMAT_VERSION, "vendors": vendors}


D_LINE_NM = 587.5618  # helium d line, where nd is defined
ND_TOLERANCE = 1e-3  # vendors' formulas reproduce their nd to ~4e-5
INDEX_RANGE = (1.0, 5.0)  # no optical glass outside (germanium, the densest, is ~4)


def _in_range(low: float, high: float) -> Callable[[float], str | None]:
    return lambda value: None if low <= value < high else f"must be in [{low:g}, {high:g})"


def _glass_entry(vendor: str, name: str, row: Fields) -> Glass:
    """One catalogue row [formula, coefficients, nd, vd, min_nm, max_nm], checked for sanity."""
    formula = row.get(
        0, int, check=lambda f: None if f in FORMULAS else f"formula {sorted(FORMULAS)}"
    )
    count = FORMULAS[formula][2]
    coefficients = row.floats(1)
    if len(coefficients) < count:
        raise row.bad_value(
            1, f"formula {formula} needs {count} coefficients, got {len(coefficients)}"
        )
    glass = Glass(
        name,
        vendor,
        formula,
        coefficients,
        nd=row.get(2, float, check=_in_range(*INDEX_RANGE)),
        vd=row.get(3, float, check=_in_range(1.0, 200.0)),
        min_wavelength_nm=row.get(4, float, check=_in_range(100.0, 1e5)),
        max_wavelength_nm=row.get(5, float, check=_in_range(100.0, 1e5)),
    )
    low, high = glass.min_wavelength_nm, glass.max_wavelength_nm
    if not low < high:
        raise row.bad_value(5, f"the range {low:g}-{high:g} nm is empty")
    with np.errstate(all="ignore"):
        index = glass.index(np.linspace(low, high, 7))
        nd = glass.index(D_LINE_NM) if low <= D_LINE_NM <= high else glass.nd
    if not np.all(np.isfinite(index) & (index >= INDEX_RANGE[0]) & (index < INDEX_RANGE[1])):
        raise row.bad_value(1, f"the coefficients give indices {np.round(index, 4).tolist()}")
    if abs(nd - glass.nd) > ND_TOLERANCE:
        raise row.bad_value(1, f"the coefficients give nd = {nd:.5f}, the entry says {glass.nd}")
    return glass


@cache
def load_glass_catalog(path: Path = GLASS_FILE) -> dict[str, dict[str, Glass]]:
    """vendor -> name -> Glass, from the bundled JSON catalogue (or another of the same format)."""
    path = Path(path)
    root = Fields(path, "", read_json(path, "glass catalogue"), "correct the glass catalogue")
    version = root.get("format_version", int)
    if version != GLASS_FORMAT_VERSION:
        raise RetinaError(
            f"glass catalogue {path} has format_version {version!r}; "
            f"this workbench reads version {GLASS_FORMAT_VERSION}"
        )
    vendors = root.table("vendors")
    root.done()
    catalog = {}
    for vendor in vendors.names():
        entry = vendors.table(vendor)
        entry.get("provenance", str)
        glasses = entry.table("glasses")
        entry.done()
        catalog[vendor] = {
            name: _glass_entry(vendor, name, glasses.sequence(name, 6)) for name in glasses.names()
        }
    return catalog


@cache
def _names() -> dict[str, dict[str, Glass]]:
    """vendor -> upper-case name -> Glass of the bundled catalogue (names are case-insensitive)."""
    return {
        vendor: {name.upper(): glass for name, glass in glasses.items()}
        for vendor, glasses in load_glass_catalog().items()
    }


def _twin(name: str) -> str:
    """The name of a glass's lead-free twin (SF5 -> N-SF5) or lead original (N-SF5 -> SF5)."""
    return name[2:] if name.startswith("N-") else f"N-{name}"


def find_glass(name: str, vendors: Sequence[str] = ()) -> Glass:
    """The glass called `name` ("VENDOR:NAME" to pick a vendor); searches `vendors` first.

    Names match whole and case-insensitively: a lead glass never resolves to its lead-free
    N- twin (SF5 is not N-SF5) nor the other way round.
    """
    catalog = _names()
    vendor, _, bare = name.upper().rpartition(":")
    order = [vendor] if vendor else [*vendors, *VENDOR_ORDER, *catalog]
    for candidate in dict.fromkeys(v.upper() for v in order):
        glass = catalog.get(candidate, {}).get(bare)
        if glass is not None:
            return glass
    twins = [f"{g.vendor}:{g.name}" for g in (v.get(_twin(bare)) for v in catalog.values()) if g]
    hint = f"; {', '.join(twins)} is another glass, not a spelling of it" if twins else ""
    raise RetinaError(
        f"unknown glass {name!r}: it is in none of the bundled catalogues "
        f"({', '.join(catalog)}){hint}; check the spelling or add the vendor's AGF file"
    )


def refractive_index(
    material: str, wavelength_nm: ArrayLike, vendors: Sequence[str] = ()
) -> NDArray:
    """Index of `material` at `wavelength_nm`: 1 for air, else from the glass catalogue."""
    lam = np.asarray(wavelength_nm, dtype=float)
    found = _index(material.strip(), tuple(lam.ravel().tolist()), tuple(vendors))
    return found.reshape(lam.shape).copy()


@lru_cache(maxsize=4096)
def _index(material: str, wavelengths_nm: tuple[float, ...], vendors: tuple[str, ...]) -> NDArray:
    """refractive_index of a flat tuple of wavelengths, cached (a design search builds the same
    lenses' systems thousands of times)."""
    if material.upper() in AIR_NAMES:
        return np.ones(len(wavelengths_nm))
    return find_glass(material, vendors).index(wavelengths_nm)
