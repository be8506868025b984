"""Feasibility of (f_r, f_c) design points over a FoV range (paper section 4.2, Figure feasRange).

A design point is feasible when every sampled FoV of the required range meets the gap, length and
vignetting constraints. Each design gets one class, by precedence: gap_screen_relay >
gap_relay_collimator > length > vignetting > feasible.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from enum import IntEnum
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.paraxial import (
    SCREEN_HEIGHT_MM,
    ParaxialLayout,
    check_fov,
    check_positive,
    paraxial_layout,
)
from retina_gui.core.preliminary.vignetting import Vignetting, cast_extremal_rays
from retina_gui.core.storage.atomic import atomic_path
from retina_gui.core.storage.schema import check_array, scalar
from retina_gui.core.storage.schema import read_npz as read_arrays

FORMAT_VERSION = 1
INCH_MM = 25.4


class DesignClass(IntEnum):
    """Class codes of a design point, lower non-zero codes taking precedence."""

    FEASIBLE = 0
    GAP_SCREEN_RELAY = 1
    GAP_RELAY_COLLIMATOR = 2
    LENGTH = 3
    VIGNETTING = 4

    @property
    def label(self) -> str:
        """The class name used in files and JSON (e.g. "gap_screen_relay")."""
        return self.name.lower()


CLASS_NAMES: tuple[str, ...] = tuple(c.label for c in DesignClass)


@dataclass(frozen=True)
class FacilityLimits:
    """Hardware limits of the facility (mm); defaults are RETINA's (paper section 4.2)."""

    screen_height_mm: float = SCREEN_HEIGHT_MM
    relay_radius_mm: float = INCH_MM
    collimator_radius_mm: float = INCH_MM
    pupil_mm: float = 10.0
    rail_max_mm: float = 850.0
    min_gap_mm: float = 100.0

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not (np.isfinite(value) and value > 0):
                raise RetinaError(f"{item.name} must be a finite positive number, got {value!r}")


DEFAULT_LIMITS = FacilityLimits()


@dataclass(frozen=True)
class Violations:
    """Which constraints a design breaks (boolean arrays of one shape)."""

    gap_screen_relay: NDArray[np.bool_]
    gap_relay_collimator: NDArray[np.bool_]
    length: NDArray[np.bool_]
    vignetting: NDArray[np.bool_]

    def classes(self) -> NDArray[np.int8]:
        """One class code per element, by precedence."""
        broken = [getattr(self, name) for name in CLASS_NAMES[1:]]
        return np.select(broken, [int(c) for c in DesignClass][1:], 0).astype(np.int8)

    def names(self) -> list[str]:
        """Names of the constraints broken anywhere, in precedence order."""
        return [name for name in CLASS_NAMES[1:] if np.any(getattr(self, name))]

    def any(self, axis: int | tuple[int, ...] | None = None) -> Violations:
        """Constraints broken for any element along `axis` (e.g. over the FoVs)."""
        return Violations(*(np.any(getattr(self, name), axis=axis) for name in CLASS_NAMES[1:]))

    def __or__(self, other: Violations) -> Violations:
        return Violations(*(getattr(self, n) | getattr(other, n) for n in CLASS_NAMES[1:]))


@dataclass(frozen=True)
class DesignEvaluation:
    """A design point at a FoV: its layout, its extremal rays and the constraints it breaks."""

    layout: ParaxialLayout
    rays: Vignetting
    violations: Violations


def evaluate_design(
    relay_focal_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    fov_deg: ArrayLike,
    limits: FacilityLimits = DEFAULT_LIMITS,
    pupil_mm: ArrayLike | None = None,
) -> DesignEvaluation:
    """Layout, vignetting at the optimal s_cam, and violated constraints (arrays broadcast).

    `pupil_mm` overrides the limits' camera pupil (the envelope varies it with the camera).
    """
    layout = paraxial_layout(relay_focal_mm, collimator_focal_mm, fov_deg, limits.screen_height_mm)
    rays = cast_extremal_rays(
        fov_deg,
        limits.pupil_mm if pupil_mm is None else pupil_mm,
        layout.collimator_focal_mm,
        limits.collimator_radius_mm,
        layout.relay_to_image_mm,
        limits.relay_radius_mm,
    )
    violations = Violations(
        gap_screen_relay=layout.screen_to_relay_mm < limits.min_gap_mm,
        gap_relay_collimator=layout.relay_to_collimator_mm < limits.min_gap_mm,
        length=layout.screen_to_collimator_mm > limits.rail_max_mm,
        vignetting=rays.vignetted,
    )
    return DesignEvaluation(layout, rays, violations)


def grid_axis(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """A map axis: a non-empty 1-D array of positive, strictly increasing values (mm)."""
    axis = check_positive(name, values)
    if axis.ndim != 1 or axis.size == 0 or np.any(np.diff(axis) <= 0):
        raise RetinaError(
            f"the {name} axis must be a non-empty 1-D array of strictly increasing values"
        )
    return axis


def class_counts(classes: ArrayLike) -> dict[str, int]:
    """Number of elements of each class, by class name."""
    tally = np.bincount(np.asarray(classes).ravel(), minlength=len(DesignClass))
    return {name: int(n) for name, n in zip(CLASS_NAMES, tally, strict=True)}


def fov_range_deg(fov_min: float = 4.0, fov_max: float = 22.0, step: float = 0.25) -> NDArray:
    """FoV samples from `fov_min` to `fov_max` every `step` degrees, both ends included."""
    check_fov([fov_min, fov_max])
    if not (step > 0 and fov_max >= fov_min):
        raise RetinaError(
            f"FoV range needs fov_min <= fov_max and step > 0, got {fov_min}, {fov_max}, {step}"
        )
    count = int(np.floor((fov_max - fov_min) / step + 1e-9)) + 1
    samples = fov_min + step * np.arange(count)
    return samples if np.isclose(samples[-1], fov_max) else np.append(samples, fov_max)


@dataclass(frozen=True)
class FeasibilityMap:
    """Class codes over a grid: `classes[i, j]` for relay_focal_mm[i], collimator_focal_mm[j]."""

    relay_focal_mm: NDArray[np.float64]
    collimator_focal_mm: NDArray[np.float64]
    fov_deg: NDArray[np.float64]
    limits: FacilityLimits
    classes: NDArray[np.int8]

    def counts(self) -> dict[str, int]:
        """Number of grid cells per class name."""
        return class_counts(self.classes)

    def class_at(self, relay_focal_mm: float, collimator_focal_mm: float) -> DesignClass:
        """Class of the grid cell nearest to a design point inside the grid."""
        indices = []
        for axis, value, name in (
            (self.relay_focal_mm, relay_focal_mm, "relay"),
            (self.collimator_focal_mm, collimator_focal_mm, "collimator"),
        ):
            if not axis[0] <= value <= axis[-1]:
                raise RetinaError(
                    f"{name} focal length {value} mm lies outside the map "
                    f"({axis[0]}-{axis[-1]} mm); widen the grid"
                )
            indices.append(int(np.abs(axis - value).argmin()))
        return DesignClass(int(self.classes[indices[0], indices[1]]))

    def save(self, path: str | Path) -> None:
        """Write the map as .npz (fr, fc, classes, fov_deg, the limits, format_version)."""
        write_npz(
            path,
            "feasibility_map",
            fr=self.relay_focal_mm,
            fc=self.collimator_focal_mm,
            classes=self.classes,
            fov_deg=self.fov_deg,
            **limits_to_arrays(self.limits),
        )


def feasibility_map(
    relay_focal_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    fov_deg: ArrayLike | None = None,
    limits: FacilityLimits = DEFAULT_LIMITS,
    max_chunk_elements: int = 2_000_000,
) -> FeasibilityMap:
    """Classify every (f_r, f_c) of two 1-D axes over the FoV samples (default 4-22 by 0.25 deg).

    FoVs are processed in chunks of at most `max_chunk_elements` grid x FoV elements.
    """
    f_r = grid_axis("relay focal length", relay_focal_mm)
    f_c = grid_axis("collimator focal length", collimator_focal_mm)
    fovs = fov_range_deg() if fov_deg is None else check_fov(np.atleast_1d(fov_deg))
    if fovs.ndim != 1:
        raise RetinaError("feasibility_map needs a 1-D array of FoV samples")
    chunk = max(1, max_chunk_elements // (f_r.size * f_c.size))
    broken = None
    for start in range(0, fovs.size, chunk):
        part = fovs[start : start + chunk]
        found = evaluate_design(f_r[:, None, None], f_c[None, :, None], part, limits)
        found = found.violations.any(axis=-1)
        broken = found if broken is None else broken | found
    return FeasibilityMap(f_r, f_c, fovs, limits, broken.classes())


def load_feasibility_map(path: str | Path) -> FeasibilityMap:
    """Read a map written by FeasibilityMap.save."""
    data = read_npz(path, "feasibility_map", ["fr", "fc", "classes", "fov_deg", *limit_keys()])
    fr, fc = file_axis(path, "fr", data["fr"]), file_axis(path, "fc", data["fc"])
    fov = check_array(path, "fov_deg", data["fov_deg"], shape=(None,))
    check_fov_array(path, "fov_deg", fov)
    classes = class_array(path, "classes", data["classes"], (fr.size, fc.size))
    return FeasibilityMap(fr, fc, fov, limits_from_arrays(data, path=path), classes)


def file_axis(path: str | Path, name: str, array: NDArray) -> NDArray[np.float64]:
    """A map axis read from `path` (see grid_axis); RetinaError naming the file and the array."""
    axis = check_array(path, name, array, shape=(None,), positive=True)
    if axis.size == 0 or np.any(np.diff(axis) <= 0):
        raise RetinaError(
            f"{path}: {name!r} must be a non-empty axis of strictly increasing values, got "
            f"{axis[:8].tolist()}; re-create the file"
        )
    return axis


def check_fov_array(path: str | Path, name: str, fov: NDArray) -> None:
    """Raise RetinaError naming `path` unless every FoV lies strictly between 0 and 180 deg."""
    if not np.all((fov > 0) & (fov < 180)):
        raise RetinaError(f"{path}: {name!r} holds FoVs outside (0, 180) degrees; re-create it")


def class_array(path: str | Path, name: str, array: NDArray, shape: tuple) -> NDArray[np.int8]:
    """Design class codes read from `path`: integers of `shape`, each a DesignClass."""
    classes = check_array(path, name, array, "iu", shape=shape)
    unknown = sorted(set(np.unique(classes).tolist()) - {int(c) for c in DesignClass})
    if unknown:
        raise RetinaError(
            f"{path}: {name!r} holds class codes {unknown[:5]}, expected "
            f"{[int(c) for c in DesignClass]}; re-create the file"
        )
    return classes.astype(np.int8)


def limit_keys(prefix: str = "") -> list[str]:
    """The .npz keys that hold FacilityLimits, each name after `prefix`."""
    return [prefix + item.name for item in fields(FacilityLimits)]


def limits_to_arrays(limits: FacilityLimits, prefix: str = "") -> dict[str, float]:
    """FacilityLimits as .npz entries (see limit_keys)."""
    return {prefix + name: value for name, value in asdict(limits).items()}


def limits_from_arrays(
    data: dict[str, NDArray], prefix: str = "", path: str | Path = "<arrays>"
) -> FacilityLimits:
    """FacilityLimits back from .npz entries written by limits_to_arrays (read from `path`)."""
    return FacilityLimits(
        **{
            item.name: float(
                scalar(path, prefix + item.name, data[prefix + item.name], "fiu", positive=True)
            )
            for item in fields(FacilityLimits)
        }
    )


def write_npz(path: str | Path, kind: str, **arrays: ArrayLike) -> None:
    """Save arrays with `kind` and this module's `format_version` (no pickles), whole or not at
    all, at exactly `path` (numpy would append .npz to a name without it)."""
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.savez_compressed(stream, format_version=FORMAT_VERSION, kind=kind, **arrays)


def read_npz(path: str | Path, kind: str, keys: list[str]) -> dict[str, NDArray]:
    """The arrays of an .npz of `kind`: its format_version and kind checked, exactly `keys`."""
    data = read_arrays(path, kind.replace("_", " "))
    version = data.pop("format_version", None)
    if version is None or version.shape != () or version.dtype.kind not in "iu":
        found = None if version is None else version.tolist()
        raise RetinaError(
            f"{path} has format_version {found!r}, expected {FORMAT_VERSION}; re-create it"
        )
    if version.item() != FORMAT_VERSION:
        raise RetinaError(
            f"{path} has format_version {version.item()!r}; this workbench reads "
            f"version {FORMAT_VERSION}; re-create the file"
        )
    found = data.pop("kind", None)
    found = found.tolist() if found is not None and found.dtype.kind == "U" else found
    if found != kind:
        raise RetinaError(f"{path} holds a {found!r}, not a {kind!r}; pick the right file")
    missing = [name for name in keys if name not in data]
    if missing:
        raise RetinaError(f"{path} lacks {', '.join(missing)}; re-create the file")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise RetinaError(
            f"{path} holds arrays {', '.join(unknown)} that no {kind!r} has; re-create the file"
        )
    return data
