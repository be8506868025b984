"""The radiometric file: the display response, the camera's black level and linearity and the
bench it was measured on in one JSON document, the emission map in a sidecar .npz beside it.

The map (two float32 arrays of the screen region the camera sees, ~18 MB at 1920 x 1200) would
swell a JSON file a hundredfold, and it is measured on its own schedule (the panel's fixed
pattern changes little; the geometry drifts with temperature), so it lives beside the
calibration, not inside it. The JSON names the sidecar and records its sha256; the sidecar's name
carries the start of that digest, so a new pair never overwrites the file an older JSON names
(a crash mid-save leaves the previous pair whole). Readers refuse a mismatched or damaged pair.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hardware.base import Bench
from retina_gui.core.calibration.bench_match import OtherBenchError, bench_seed
from retina_gui.core.errors import RetinaError
from retina_gui.core.radiometry.emission import EmissionMap, emission_from_arrays, fits_screen
from retina_gui.core.radiometry.response import DisplayResponse, response_from_dict
from retina_gui.core.storage.atomic import write_bytes_atomic, write_text_atomic
from retina_gui.core.storage.documents import check_document
from retina_gui.core.storage.schema import MAX_NPZ_BYTES, Fields, read_json, read_npz

FORMAT_VERSION = 1
KIND = "retina-radiometry"
ADVICE = "measure the radiometry again (`retina radiometry`)"
SIDECAR = "{stem}.emission.{digest}.npz"
DIGEST_CHARS = 12
MAX_SIDE_PX = 100_000


@dataclass(frozen=True)
class CameraLinearity:
    """The camera's radiometric by-products: dark level and noise, and how linear it is.

    `max_deviation` is the largest relative departure of the black-subtracted signal from a line
    through zero against exposure, over the signals up to `linear_limit_dn` (the largest one
    measured that stays within 1 % of the line)."""

    black_level_dn: float
    noise_dn: float
    max_deviation: float
    linear_limit_dn: float

    def to_dict(self) -> dict:
        return {
            "black_level_dn": self.black_level_dn,
            "noise_dn": self.noise_dn,
            "max_deviation": self.max_deviation,
            "linear_limit_dn": self.linear_limit_dn,
        }


@dataclass(frozen=True)
class Radiometry:
    """A bench's measured radiometry (display response, camera figures, optional emission map)."""

    response: DisplayResponse
    camera: CameraLinearity
    emission: EmissionMap | None = None
    metadata: dict = field(default_factory=dict)  # bench identity, temperature, time, exposures
    statistics: dict = field(default_factory=dict)  # summary figures of the measurement


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def save_radiometry(path: str | Path, radiometry: Radiometry) -> Path:
    """Write the radiometric file (and its emission sidecar) whole or not at all; sidecars of
    earlier saves to the same path are removed once the new JSON is in place."""
    path = Path(path)
    document: dict[str, Any] = {
        "kind": KIND,
        "format_version": FORMAT_VERSION,
        "metadata": radiometry.metadata,
        "statistics": radiometry.statistics,
        "response": radiometry.response.to_dict(),
        "camera": radiometry.camera.to_dict(),
    }
    sidecar = None
    if radiometry.emission is not None:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **radiometry.emission.to_arrays())
        data = buffer.getvalue()
        digest = _sha256(data)
        sidecar = path.with_name(SIDECAR.format(stem=path.stem, digest=digest[:DIGEST_CHARS]))
        write_bytes_atomic(sidecar, data)
        height, width = radiometry.emission.shape
        document["emission"] = {"file": sidecar.name, "sha256": digest, "size": [width, height]}
    write_text_atomic(path, json.dumps(document, indent=1))
    for old in path.parent.glob(SIDECAR.format(stem=path.stem, digest="*")):
        if old != sidecar:
            old.unlink(missing_ok=True)
    return path


def _size(value: list) -> str | None:
    ok = len(value) == 2 and all(
        isinstance(v, int) and not isinstance(v, bool) and 0 < v <= MAX_SIDE_PX for v in value
    )
    return None if ok else f"must be [width, height] in 1..{MAX_SIDE_PX} px"


def _load_emission(path: Path, fields: Fields, screen_size: tuple[int, int] | None) -> EmissionMap:
    name = fields.get("file", str)
    digest = fields.get("sha256", str)
    width, height = fields.get("size", list, check=_size)
    fields.done()
    sidecar = path.with_name(name)
    if Path(name).name != name or not name.endswith(".npz"):
        raise RetinaError(f"{path}: 'emission.file' must be a .npz file name beside it; {ADVICE}")
    if not sidecar.is_file():
        raise RetinaError(
            f"{path}: its emission map {sidecar} is missing; copy it beside the radiometric "
            f"file, or {ADVICE}"
        )
    if sidecar.stat().st_size > MAX_NPZ_BYTES:
        raise RetinaError(f"{sidecar}: larger than any emission map; {ADVICE}")
    data = sidecar.read_bytes()
    if _sha256(data) != digest:
        raise RetinaError(
            f"{sidecar} does not match {path} (its sha256 differs: replaced or damaged); copy the "
            f"pair together, or {ADVICE}"
        )
    emission = emission_from_arrays(read_npz(sidecar, "emission map"), sidecar)
    if emission.shape != (height, width):
        raise RetinaError(
            f"{sidecar}: a {emission.shape[1]} x {emission.shape[0]} px map, {path} records "
            f"{width} x {height}; copy the pair together, or {ADVICE}"
        )
    if screen_size is not None and not fits_screen(emission, *screen_size):
        raise RetinaError(
            f"{path}: its emission map ({width} x {height} px at {emission.x0}, {emission.y0}) "
            f"leaves the {screen_size[0]} x {screen_size[1]} px display it records; {ADVICE}"
        )
    return emission


def _non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def radiometry_from_dict(data: Any, path: Path | str = "<radiometry>") -> Radiometry:
    """Rebuild a Radiometry from the JSON document at `path` (its sidecar read beside it)."""
    path = Path(path)
    check_document(data, KIND, FORMAT_VERSION, path, "RETINA radiometric file", ADVICE)
    root = Fields(path, "", data, ADVICE)
    root.get("kind", str)
    root.get("format_version", int)
    metadata = root.get("metadata", dict, {})
    statistics = root.get("statistics", dict, {})
    response = response_from_dict(root.get("response", dict), path)
    camera_fields = root.table("camera")
    camera = CameraLinearity(
        *(
            camera_fields.get(key, float, check=_non_negative)
            for key in ("black_level_dn", "noise_dn", "max_deviation", "linear_limit_dn")
        )
    )
    camera_fields.done()
    emission = None
    if root.has("emission"):
        size = metadata.get("display_size")
        screen = tuple(size) if isinstance(size, list) and _size(size) is None else None
        emission = _load_emission(path, root.table("emission"), screen)
    root.done()
    return Radiometry(response, camera, emission, metadata, statistics)


def load_radiometry(path: str | Path) -> Radiometry:
    """Read a radiometric file and its emission sidecar; RetinaError naming the file otherwise."""
    path = Path(path)
    if not path.exists():
        raise RetinaError(f"radiometric file {path} does not exist; run `retina radiometry`")
    return radiometry_from_dict(read_json(path, "radiometric file"), path)


def check_radiometry_bench(radiometry: Radiometry, bench: Bench) -> list[str]:
    """Refuse (OtherBenchError) a radiometry of a display of another bit depth or size, whose
    curve or map cannot apply; return warnings about another display, camera or simulated seed
    by name, whose panel is another one."""
    display, metadata = bench.display, radiometry.metadata
    size = metadata.get("display_size")
    if radiometry.response.bit_depth != display.bit_depth or (
        size is not None and size != [display.width, display.height]
    ):
        raise OtherBenchError(
            f"the radiometry was measured on a {radiometry.response.bit_depth}-bit display of "
            f"{size} px, this one is {display.bit_depth}-bit {display.width} x {display.height}: "
            "measure this bench's radiometry (`retina radiometry`)"
        )
    found = [
        f"{key} {metadata[key]!r} then, {name!r} now"
        for key, name in (("display", display.name), ("camera", bench.camera.name))
        if key in metadata and metadata[key] != name
    ]
    if metadata.get("simulated") and metadata.get("seed") != bench_seed(bench):
        found.append(f"simulated bench seed {metadata.get('seed')} then, {bench_seed(bench)} now")
    if not found:
        return []
    return [
        "the radiometry was measured on another bench (" + "; ".join(found) + "): its curve "
        "and emission map may not fit this panel; measure this bench (`retina radiometry`)"
    ]
