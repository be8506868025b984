"""Readers for vendors' Zemax files: .zmx lens files (text) and .zmf lens catalogues (binary).

A .zmx file is read for its sequential surfaces: SURF, CURV, DISZ, GLAS, DIAM and STOP (and GCAT
for the glass catalogue order). The lens is the span from the first surface followed by glass to
the last glass-to-air surface; object, stop-only and image surfaces around it are dropped.

A .zmf catalogue is a little-endian uint32 format version (1001) followed by records: a 144-byte
header (name: 100 bytes; version, element count, shape, aspheric, GRIN and toroidal flags and the
description length: 7 uint32; EFL and entrance-pupil diameter: 2 float64) and the description,
which is the lens's .zmx text XOR-ed with a key stream derived from EFL and EPD.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.config import read_bytes
from retina_gui.core.design.glass import find_glass, read_text
from retina_gui.core.design.prescription import MAX_LENS_MM, Lens, LensSurface
from retina_gui.core.errors import RetinaError

ZMF_VERSION = 1001
MAX_ZMF_BYTES = 256 * 2**20  # vendors' whole catalogues are tens of MB
ZMF_HEADER = struct.Struct("<100s7I2d")
SUPPORTED_TYPES = {"STANDARD"}


def _number(fields: list[str], source: str, line: int, keyword: str) -> float:
    """The value of a keyword line: a finite number, or inf where Zemax writes INFINITY."""
    try:
        text = fields[1]
    except IndexError:
        raise RetinaError(f"{source}, line {line}: {keyword} has no value") from None
    if text.upper() in ("INFINITY", "INF"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise RetinaError(f"{source}, line {line}: {keyword} value {text!r} is not a number")
    return value


def parse_zmx(text: str, source: str = "<zmx>", part: str | None = None) -> Lens:
    """The lens a .zmx text describes; errors name `source`, the line and the problem."""
    surfaces: list[dict] = []
    vendors: tuple[str, ...] = ()
    name = ""
    for number, raw_line in enumerate(text.splitlines(), start=1):
        fields = raw_line.split()
        if not fields:
            continue
        keyword = fields[0].upper()
        if keyword == "SURF":
            surfaces.append({"line": number, "curv": 0.0, "disz": 0.0, "glass": "", "diam": None})
            continue
        if keyword == "NAME" and len(fields) > 1:
            name = fields[1]
        elif keyword == "GCAT":
            vendors = tuple(v.upper() for v in fields[1:])
        if not surfaces or not raw_line[:1].isspace():
            continue
        surface = surfaces[-1]
        if keyword == "CURV":
            surface["curv"] = _number(fields, source, number, keyword)
        elif keyword == "DISZ":
            surface["disz"] = _number(fields, source, number, keyword)
        elif keyword == "DIAM":
            surface["diam"] = _number(fields, source, number, keyword)
        elif keyword == "GLAS":
            if len(fields) < 2:
                raise RetinaError(f"{source}, line {number}: GLAS names no glass")
            if fields[1].upper() == "MIRROR":
                raise RetinaError(f"{source}, line {number}: mirrors are not supported")
            surface["glass"] = "" if fields[1].upper() == "AIR" else fields[1]
            surface["glass_line"] = number
        elif keyword == "TYPE" and fields[1:2] and fields[1].upper() not in SUPPORTED_TYPES:
            raise RetinaError(
                f"{source}, line {number}: surface type {fields[1]} is not supported; the tracer "
                "handles spherical (STANDARD) surfaces only"
            )
        elif keyword == "CONI" and _number(fields, source, number, keyword) != 0:
            raise RetinaError(
                f"{source}, line {number}: conic surfaces are not supported (spheres only)"
            )
    glass_at = [i for i, s in enumerate(surfaces) if s["glass"]]
    if not glass_at:
        raise RetinaError(f"{source}: no surface is followed by glass (no GLAS line): no lens here")
    first, last = glass_at[0], glass_at[-1] + 1
    if last >= len(surfaces):
        raise RetinaError(f"{source}, line {surfaces[-1]['line']}: the lens ends inside glass")
    lens_surfaces = []
    for surface in surfaces[first : last + 1]:
        if surface["diam"] is None:
            raise RetinaError(f"{source}, line {surface['line']}: lens surface has no DIAM line")
        if not math.isfinite(surface["disz"]) and surface is not surfaces[last]:
            raise RetinaError(f"{source}, line {surface['line']}: infinite thickness inside a lens")
        if surface["glass"]:
            try:
                find_glass(surface["glass"], vendors)
            except RetinaError as error:
                raise RetinaError(f"{source}, line {surface['glass_line']}: {error}") from None
        curvature = surface["curv"]
        lens_surfaces.append(
            LensSurface(
                radius_mm=1 / curvature if curvature else math.inf,
                thickness_mm=surface["disz"] if surface is not surfaces[last] else 0.0,
                material=surface["glass"],
                semi_diameter_mm=surface["diam"],
            )
        )
    _, _, after_name = text.partition("NAME")
    try:
        return Lens(
            part=part or name or Path(source).stem,
            surfaces=tuple(lens_surfaces),
            description=" ".join(after_name.partition("\n")[0].split()[1:]),
            provenance=f"Zemax file {source}",
            glass_vendors=vendors,
        )
    except RetinaError as error:
        raise RetinaError(f"{source}: {error}") from None


def read_zmx(path: str | Path) -> Lens:
    """The lens of a vendor's .zmx file (UTF-16 or Latin-1 text)."""
    path = Path(path)
    return parse_zmx(read_text(path, "Zemax lens file"), str(path))


def zmf_key(length: int, efl: float, epd: float) -> np.ndarray:
    """The key stream of a .zmf description: digits 4-6 of '%.8e' of k_i, modulo 256,
    k_i = 13.2 (v + sin(17 (i + 3))) (i + 1), v = cos(655 deg * cos(6 EFL + 3 EPD)) + cos(...)."""
    v = math.cos(6 * efl + 3 * epd)
    v = math.cos(655 * math.pi / 180 * v) + v
    i = np.arange(length, dtype=float)
    k = 13.2 * (v + np.sin(17 * (i + 3))) * (i + 1)
    magnitude = np.abs(k)
    exponent = np.floor(np.log10(magnitude))
    mantissa = np.rint(magnitude / 10.0**exponent * 1e8).astype(np.int64)  # 9 significant digits
    overflow = mantissa >= 10**9  # rounding carried into a new digit (9.99999999x -> 10.0)
    mantissa = np.where(overflow, mantissa // 10, mantissa)
    # '%.8e' of k >= 0 is 'd.dddddddde..': characters 4-6 are significant digits 4-6; a minus sign
    # shifts them to digits 3-5.
    digits = np.where(k < 0, mantissa // 10**4, mantissa // 10**3) % 1000
    return (digits % 256).astype(np.uint8)


@dataclass(frozen=True)
class ZmfRecord:
    name: str
    elements: int
    aspheric: bool
    efl_mm: float
    epd_mm: float
    text: str


def read_zmf_records(path: str | Path) -> list[ZmfRecord]:
    """Every record of a .zmf catalogue with its decoded .zmx text."""
    path = Path(path)
    data = read_bytes(path, "Zemax lens catalogue", RetinaError, MAX_ZMF_BYTES)
    if len(data) < 4 or struct.unpack_from("<I", data)[0] != ZMF_VERSION:
        raise RetinaError(
            f"{path}: not a Zemax .zmf catalogue (it must start with format version {ZMF_VERSION})"
        )
    records, offset = [], 4
    while offset < len(data):
        if offset + ZMF_HEADER.size > len(data):
            raise RetinaError(f"{path}: truncated record header at byte {offset}")
        name, _, elements, _, aspheric, grin, toroidal, size, efl, epd = ZMF_HEADER.unpack_from(
            data, offset
        )
        offset += ZMF_HEADER.size
        if offset + size > len(data):
            raise RetinaError(f"{path}: record at byte {offset} runs past the end of the file")
        if not (0 < efl < MAX_LENS_MM or -MAX_LENS_MM < efl < 0) or not 0 < epd < MAX_LENS_MM:
            raise RetinaError(
                f"{path}: record at byte {offset} gives EFL {efl!r} and EPD {epd!r} mm; a lens "
                f"needs a non-zero EFL and a positive EPD below {MAX_LENS_MM:g} mm: the file is "
                "corrupt"
            )
        raw = np.frombuffer(data, np.uint8, size, offset)
        offset += size
        text = (raw ^ zmf_key(size, efl, epd)).tobytes().decode("latin-1")
        label = name.split(b"\0", 1)[0].decode("latin-1")
        if not text.startswith("VERS"):
            raise RetinaError(f"{path}: record {label!r} does not decode to Zemax lens text")
        records.append(
            ZmfRecord(label, elements, bool(aspheric or grin or toroidal), efl, epd, text)
        )
    return records


def read_zmf(path: str | Path, parts: list[str] | None = None) -> dict[str, Lens]:
    """Lenses of a .zmf catalogue: the named `parts` (all of them must be there and spherical),
    or, without `parts`, every spherical lens in it."""
    records = {r.name: r for r in read_zmf_records(path)}
    if parts is not None:
        missing = [p for p in parts if p not in records]
        if missing:
            raise RetinaError(f"{path}: no lens named {', '.join(missing)} in this catalogue")
        return {p: parse_zmx(records[p].text, f"{path}:{p}", p) for p in parts}
    lenses = {}
    for name, record in records.items():
        if record.aspheric:
            continue
        try:
            lenses[name] = parse_zmx(record.text, f"{path}:{name}", name)
        except RetinaError:
            continue  # conic, mirror or other surfaces the tracer does not model
    if not lenses:
        raise RetinaError(
            f"{path}: none of its {len(records)} lenses is one the tracer models (spherical "
            "surfaces and catalogued glasses); pick another catalogue or name the parts"
        )
    return lenses
