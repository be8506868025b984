"""The facility as a real optical system: screen -> relay -> collimator -> camera (section 4.3).

A design names the relay and collimator lenses (catalogue parts, ':R' for reversed) and their air
gaps. For a camera objective and f-number the paraxial model places it: each lens group reduces to
its equivalent thick lens (ABCD at 587.6 nm), `lens_systems.stage_positions` puts the screen, relay
and collimator where the camera FoV is served, and the camera pupil goes where the vignetting
model's s_cam puts it. The camera is an ideal lens of the objective's focal length at its stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, minimize_scalar

from hardware.config import read_toml
from retina_gui import __version__
from retina_gui.core.design.analysis import FRAUNHOFER_NM, ObjectSpec, SpotDiagram, spot_diagram
from retina_gui.core.design.catalog import LensCatalog, load_catalog
from retina_gui.core.design.tracer import (
    OpticalSystem,
    PupilSampling,
    Surface,
    hexapolar,
    stack,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.lens_systems import (
    EquivalentLens,
    equivalent_lens,
    stage_positions,
)
from retina_gui.core.preliminary.paraxial import SCREEN_HEIGHT_MM, paraxial_layout
from retina_gui.core.preliminary.vignetting import optimal_camera_distance_mm
from retina_gui.core.storage.atomic import atomic_path, write_text_atomic
from retina_gui.core.storage.schema import Fields

DESIGN_FORMAT_VERSION = 1
DESIGN_DIR = Path(__file__).resolve().parents[3] / "resources" / "designs"
# The paper's spot tables: screen heights and the detector height that 9.6 mm on the screen
# reaches (4.41 mm for both objectives), i.e. a sensor 11.75 * 4.41 / 9.6 mm high.
TABLE_SCREEN_MM = (0.0, 3.2, 6.4, 9.6)
SENSOR_HEIGHT_MM = SCREEN_HEIGHT_MM * 4.41 / 9.6
CAMERA_CLEARANCE_MM = 2.0  # the camera pupil sits at least this far behind the collimator
CAMERA_PLACEMENTS = ("vignetting", "best")  # least-vignetting pupil distance, or spot-fitted
FOCUS_CRITERIA = ("sum", "worst")  # summed squared field spots, or the worst field's (minimax)
CLEAR_APERTURES = ("clear", "full")  # lenses cut to clear apertures and mounts, or to their edges
VIGNETTING_PENALTY_UM2 = 1e6  # focus cost of losing every ray of one field
MAX_LENGTH_MM = 10_000.0  # no facility length (a gap, a sensor or screen height) is 10 m


@dataclass(frozen=True)
class LensGroup:
    """A lens system: catalogue parts in light order (':R' reversed), the air gaps between and
    optionally the inner diameter of the lens tube holding them, which clips every face of the
    group further than the lenses' clear apertures (a straight ray is farthest from the axis at
    a face, so the tube wall between the faces clips nothing more)."""

    parts: tuple[str, ...]
    gaps_mm: tuple[float, ...] = ()
    mount_diameter_mm: float | None = None

    def __post_init__(self) -> None:
        if not self.parts or len(self.gaps_mm) != len(self.parts) - 1:
            raise RetinaError(
                f"a lens group needs n >= 1 lenses and n - 1 gaps, got {list(self.parts)} with "
                f"gaps {list(self.gaps_mm)}"
            )
        if any(not g >= 0 for g in self.gaps_mm):
            raise RetinaError(f"air gaps must be >= 0 mm, got {list(self.gaps_mm)}")
        if self.mount_diameter_mm is not None and not 0 < self.mount_diameter_mm <= MAX_LENGTH_MM:
            raise RetinaError(
                f"a mount's inner diameter must be in (0, {MAX_LENGTH_MM:g}] mm, got "
                f"{self.mount_diameter_mm}"
            )


@dataclass(frozen=True)
class FacilityDesign:
    """Relay and collimator lens groups plus what the design file records about them."""

    name: str
    relay: LensGroup
    collimator: LensGroup
    description: str = ""
    sensor_height_mm: float = SENSOR_HEIGHT_MM
    screen_height_mm: float = SCREEN_HEIGHT_MM  # the screen's short side, which the FoV fills
    notes: dict = field(default_factory=dict, compare=False)


def _part_problem(part: str) -> str | None:
    """What is wrong with a part name (None if nothing): a catalogue part with an optional ':F'
    or ':R', or IDEAL:<focal mm> with a finite non-zero focal length."""
    name, _, orientation = part.strip().partition(":")
    if name.upper() == IDEAL_PREFIX[:-1]:
        try:
            focal = float(orientation)
        except ValueError:
            focal = math.nan
        return None if math.isfinite(focal) and focal != 0 else "IDEAL:<focal mm> needs a focal"
    if not name:
        return "a part number must not be empty"
    if orientation.upper() not in ("", "F", "R"):
        return "orientation must be ':F' (as sold) or ':R' (reversed)"
    return None


def _group(root: Fields, key: str) -> LensGroup:
    table = root.table(key)
    parts = table.sequence("lenses")
    gaps = table.floats("gaps_mm", default=())
    if any(not 0 <= gap <= MAX_LENGTH_MM for gap in gaps):
        raise table.bad_value("gaps_mm", f"gaps must be in [0, {MAX_LENGTH_MM:g}] mm")
    group = LensGroup(
        tuple(parts.get(i, str, check=_part_problem) for i in parts.names()),
        tuple(gaps),
        table.get("mount_diameter_mm", float, None, _length),
    )
    table.done()
    return group


def _length(value: float) -> str | None:
    return None if 0 < value <= MAX_LENGTH_MM else f"must be a length in (0, {MAX_LENGTH_MM:g}] mm"


def load_design(path: str | Path) -> FacilityDesign:
    """Read a design TOML file (format_version 1)."""
    path = Path(path)
    data = read_toml(path, "design file", RetinaError, DESIGN_FORMAT_VERSION)
    root = Fields(path, "", data, "correct the design file")
    try:
        design = FacilityDesign(
            name=root.get("name", str, path.stem),
            relay=_group(root, "relay"),
            collimator=_group(root, "collimator"),
            description=root.get("description", str, ""),
            sensor_height_mm=root.get("sensor_height_mm", float, SENSOR_HEIGHT_MM, _length),
            screen_height_mm=root.get("screen_height_mm", float, SCREEN_HEIGHT_MM, _length),
            notes=root.table("search", {}).data,
        )
        root.get("workbench_version", str, "")  # the workbench that wrote it, when one did
    except RetinaError as error:
        if str(path) in str(error):
            raise
        raise RetinaError(f"{path}: {error}") from None
    root.done()
    return design


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(round(value, 6))
    return str(value)


def design_to_toml(design: FacilityDesign) -> str:
    """The design file text; `design.notes` goes into a [search] table."""
    lines = [
        f"format_version = {DESIGN_FORMAT_VERSION}",
        f"workbench_version = {_toml_value(__version__)}",
        f"name = {_toml_value(design.name)}",
        f"description = {_toml_value(design.description)}",
        f"sensor_height_mm = {_toml_value(float(design.sensor_height_mm))}",
        f"screen_height_mm = {_toml_value(float(design.screen_height_mm))}",
    ]
    for key, group in (("relay", design.relay), ("collimator", design.collimator)):
        lines += [
            "",
            f"[{key}]",
            f"lenses = {_toml_value(list(group.parts))}",
            f"gaps_mm = {_toml_value([float(g) for g in group.gaps_mm])}",
        ]
        if group.mount_diameter_mm is not None:
            lines.append(f"mount_diameter_mm = {_toml_value(float(group.mount_diameter_mm))}")
    if design.notes:
        lines += ["", "[search]"] + [f"{k} = {_toml_value(v)}" for k, v in design.notes.items()]
    return "\n".join(lines) + "\n"


def save_design(design: FacilityDesign, path: str | Path) -> None:
    write_text_atomic(path, design_to_toml(design))


IDEAL_PREFIX = "IDEAL:"  # a part "IDEAL:86.8" is an ideal lens of 86.8 mm, 1 inch in radius
IDEAL_SEMI_DIAMETER_MM = 25.4


def _part_surfaces(part: str, catalog: LensCatalog, z_mm: float) -> list[Surface]:
    if part.upper().startswith(IDEAL_PREFIX):
        try:
            focal = float(part[len(IDEAL_PREFIX) :])
        except ValueError:
            raise RetinaError(f"ideal lens {part!r} must read IDEAL:<focal mm>") from None
        return [Surface(z_mm, 0.0, IDEAL_SEMI_DIAMETER_MM, "", focal, (), part)]
    return stack([catalog.get(part)], [], z_mm)


def _sag_mm(surface: Surface, r_mm: NDArray[np.float64]) -> NDArray[np.float64]:
    c = surface.curvature
    return c * r_mm**2 / (1 + np.sqrt(np.clip(1 - (c * r_mm) ** 2, 0.0, None)))


def minimum_gaps_mm(
    group: LensGroup, catalog: LensCatalog, clearance_mm: float = 0.0
) -> tuple[float, ...]:
    """The smallest vertex-to-vertex air gaps that leave `clearance_mm` of air between each pair
    of neighbouring lenses across their common clear aperture (curved faces can meet at the rim
    before their vertices do)."""
    lenses = [_part_surfaces(part, catalog, 0.0) for part in group.parts]
    return tuple(
        clearance_mm + _rim_intrusion_mm(front[-1], back[0])
        for front, back in zip(lenses, lenses[1:], strict=False)
    )


@lru_cache(maxsize=4096)
def _rim_intrusion_mm(last: Surface, first: Surface) -> float:
    """How far `last` reaches past `first`'s vertex plane out to the smaller glass's edge,
    relative to the vertices (0 when they only meet on axis)."""
    r = np.linspace(0.0, min(last.rim_mm, first.rim_mm), 65)
    return float(np.max(_sag_mm(last, r) - _sag_mm(first, r)))


def group_surfaces(group: LensGroup, catalog: LensCatalog, z_mm: float = 0.0) -> list[Surface]:
    """Surfaces of a lens group whose first vertex sits at `z_mm` (ideal parts included), each
    transmitting inside its lens's clear aperture and the group's mount; lenses whose faces would
    cut into each other at these gaps are an error."""
    for number, (gap, least) in enumerate(
        zip(group.gaps_mm, minimum_gaps_mm(group, catalog), strict=True)
    ):
        if gap < least - 1e-9:
            raise RetinaError(
                f"lenses {group.parts[number]} and {group.parts[number + 1]} would touch inside "
                f"their diameter at a {gap:g} mm gap: make it at least {least:.3f} mm"
            )
    surfaces, z = [], z_mm
    for number, part in enumerate(group.parts):
        found = _part_surfaces(part, catalog, z)
        surfaces += found
        z = found[-1].z_mm + (group.gaps_mm[number] if number < len(group.gaps_mm) else 0.0)
    if group.mount_diameter_mm is None:
        return surfaces
    bore = group.mount_diameter_mm / 2
    return [
        replace(
            s, semi_diameter_mm=min(s.semi_diameter_mm, bore), mechanical_semi_diameter_mm=s.rim_mm
        )
        for s in surfaces
    ]


def element_surfaces(
    group: LensGroup, catalog: LensCatalog, z_mm: float = 0.0
) -> list[list[Surface]]:
    """group_surfaces split into its lenses (each lens's surfaces, in light order)."""
    surfaces = group_surfaces(group, catalog, z_mm)
    counts = [len(_part_surfaces(part, catalog, 0.0)) for part in group.parts]
    starts = np.cumsum([0, *counts])
    return [surfaces[a:b] for a, b in zip(starts[:-1], starts[1:], strict=True)]


def at_aperture(
    design: FacilityDesign, catalog: LensCatalog, aperture: str
) -> tuple[FacilityDesign, LensCatalog]:
    """The design and catalogue as traced with `aperture` (CLEAR_APERTURES): "clear", each lens
    cut to its clear aperture and the design's mounts; "full", every lens transmitting to its
    mechanical edge and no mount (as the workbench traced before clear apertures)."""
    if aperture not in CLEAR_APERTURES:
        raise RetinaError(f"aperture must be one of {CLEAR_APERTURES}, got {aperture!r}")
    if aperture == "clear":
        return design, catalog
    groups = {
        key: replace(getattr(design, key), mount_diameter_mm=None)
        for key in ("relay", "collimator")
    }
    return replace(design, **groups), catalog.full_apertures()


def group_equivalent(
    group: LensGroup, catalog: LensCatalog, wavelength_nm: float = 587.6
) -> EquivalentLens:
    """Equivalent thick lens of a lens group (principal planes from its vertices)."""
    system = OpticalSystem(tuple(group_surfaces(group, catalog)), stop=0)
    return equivalent_lens(system.paraxial_matrix(wavelength_nm), system.surfaces[-1].z_mm)


@dataclass(frozen=True)
class FacilityModel:
    """A placed facility: the traced system (screen at z = 0) and where everything sits (mm)."""

    design: FacilityDesign
    objective_mm: float
    fnum: float
    fov_deg: float
    system: OpticalSystem
    relay_focal_mm: float
    collimator_focal_mm: float
    magnification: float
    relay_z_mm: float
    collimator_z_mm: float
    camera_z_mm: float
    screen_shift_mm: float = 0.0
    camera_shift_mm: float = 0.0

    @property
    def detector_z_mm(self) -> float:
        return self.camera_z_mm + self.objective_mm

    @property
    def length_mm(self) -> float:
        """Screen to camera pupil."""
        return self.camera_z_mm - self.screen_shift_mm


def build_facility(
    design: FacilityDesign,
    objective_mm: float,
    fnum: float,
    catalog: LensCatalog | None = None,
    screen_shift_mm: float = 0.0,
    camera_shift_mm: float = 0.0,
) -> FacilityModel:
    """Place `design` for a camera of focal `objective_mm` at f/`fnum`; the screen stays at z = 0
    and `screen_shift_mm` moves the lenses and camera away from it (the focusing adjustment);
    `camera_shift_mm` moves the camera pupil from its least-vignetting distance (camera_range_mm
    gives the shifts the paraxial vignetting limit allows)."""
    if not (objective_mm > 0 and fnum > 0):
        raise RetinaError(
            f"objective focal length and f-number must be > 0, got {objective_mm}, {fnum}"
        )
    catalog = catalog or load_catalog()
    relay = group_equivalent(design.relay, catalog)
    collimator = group_equivalent(design.collimator, catalog)
    fov_deg = math.degrees(2 * math.atan(design.sensor_height_mm / (2 * objective_mm)))
    positions = stage_positions(relay, collimator, fov_deg, design.screen_height_mm)
    relay_z = float(positions.relay_first_vertex_mm) + screen_shift_mm
    collimator_z = float(positions.collimator_first_vertex_mm) + screen_shift_mm
    relay_end = relay_z + float(relay.length_mm)
    if relay_z <= 0 or collimator_z <= relay_end:
        raise RetinaError(
            f"design {design.name}: the lens groups overlap the screen or each other at this "
            "field of view; use longer focal lengths or shorter groups"
        )
    pupil = objective_mm / fnum
    s_ri = float(
        paraxial_layout(
            relay.focal_mm, collimator.focal_mm, fov_deg, design.screen_height_mm
        ).relay_to_image_mm
    )
    relay_surfaces = group_surfaces(design.relay, catalog, relay_z)
    collimator_surfaces = group_surfaces(design.collimator, catalog, collimator_z)
    radius_r = min(s.semi_diameter_mm for s in relay_surfaces)
    radius_c = min(s.semi_diameter_mm for s in collimator_surfaces)
    s_cam = float(
        optimal_camera_distance_mm(fov_deg, pupil, s_ri, collimator.focal_mm, radius_r, radius_c)
    )
    collimator_end = collimator_z + float(collimator.length_mm)
    camera_z = max(
        collimator_end + float(collimator.back_principal_mm) + s_cam + camera_shift_mm,
        collimator_end + CAMERA_CLEARANCE_MM,
    )
    surfaces = [
        *relay_surfaces,
        *collimator_surfaces,
        Surface(camera_z, 0.0, pupil / 2, "", float(objective_mm), (), "camera"),
    ]
    system = OpticalSystem(tuple(surfaces), stop=len(surfaces) - 1)
    return FacilityModel(
        design,
        float(objective_mm),
        float(fnum),
        fov_deg,
        system,
        float(relay.focal_mm),
        float(collimator.focal_mm),
        float(positions.magnification),
        relay_z,
        collimator_z,
        camera_z,
        screen_shift_mm,
        camera_z - (collimator_end + float(collimator.back_principal_mm) + s_cam),
    )


def camera_range_mm(
    design: FacilityDesign, objective_mm: float, fnum: float, catalog: LensCatalog | None = None
) -> tuple[float, float]:
    """Camera shifts (mm, from the least-vignetting pupil distance) that keep L%max <= 100: the
    s_cam interval where the extremal rays clear both groups (section 4.2, r_c <= R_c and
    r_r <= R_r) and the pupil stays CAMERA_CLEARANCE_MM behind the collimator."""
    catalog = catalog or load_catalog()
    model = build_facility(design, objective_mm, fnum, catalog)
    relay = group_equivalent(design.relay, catalog)
    collimator = group_equivalent(design.collimator, catalog)
    t = math.tan(math.radians(model.fov_deg) / 2)
    h = objective_mm / fnum / 2
    f_c = float(collimator.focal_mm)
    layout = paraxial_layout(relay.focal_mm, f_c, model.fov_deg, design.screen_height_mm)
    s_ri = float(layout.relay_to_image_mm)
    k, gap = s_ri / f_c, s_ri + f_c
    radius_r = min(s.semi_diameter_mm for s in group_surfaces(design.relay, catalog))
    radius_c = min(s.semi_diameter_mm for s in group_surfaces(design.collimator, catalog))
    s_cam = model.camera_z_mm - (model.collimator_z_mm + float(collimator.length_mm))
    s_cam -= float(collimator.back_principal_mm)
    clearance = CAMERA_CLEARANCE_MM - float(collimator.back_principal_mm)
    low = max((gap - (radius_r - k * h) / t) / k, 0.0, clearance)
    high = min((radius_c - h) / t, (gap + (radius_r - k * h) / t) / k)
    if not low <= s_cam <= high:
        return (0.0, 0.0)  # already vignetting: the camera stays where it vignettes least
    return (low - s_cam, high - s_cam)


def facility_spots(
    model: FacilityModel,
    screen_mm: Sequence[float] = TABLE_SCREEN_MM,
    pupil: PupilSampling | None = None,
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
    weights: Sequence[float] | None = None,
) -> SpotDiagram:
    """Spot diagram on the camera's detector for points `screen_mm` high on the screen, the
    camera stop sampled by `pupil` (default the pupil quadrature), wavelengths weighted by
    `weights` (default equal)."""
    obj = ObjectSpec(tuple(screen_mm), 0.0)
    return spot_diagram(
        model.system, obj, model.detector_z_mm, wavelengths_nm, pupil, weights=weights
    )


def searched_placement(
    design: FacilityDesign, objective_mm: float, fnum: float
) -> tuple[float, float] | None:
    """The (screen, camera) shifts the design search fitted for this objective and f-number, as
    its design file records them, or None."""
    notes = design.notes
    try:
        if not math.isclose(float(notes["fnum"]), fnum):
            return None
        objectives = [float(f) for f in notes["objectives_mm"]]
        index = next(i for i, f in enumerate(objectives) if math.isclose(f, objective_mm))
        return float(notes["screen_shifts_mm"][index]), float(notes["camera_shifts_mm"][index])
    except (KeyError, TypeError, ValueError, IndexError, StopIteration):
        return None


def focus_facility(
    design: FacilityDesign,
    objective_mm: float,
    fnum: float,
    catalog: LensCatalog | None = None,
    screen_mm: Sequence[float] = TABLE_SCREEN_MM,
    pupil: PupilSampling | None = None,
    range_mm: float = 20.0,
    camera: str = "vignetting",
    criterion: str = "sum",
    on_trace: Callable[[int], None] | None = None,
    weights: Sequence[float] | None = None,
) -> FacilityModel:
    """The placement whose screen distance minimises the summed squared polychromatic RMS spot
    over `screen_mm` (focusing the screen stage, as an operator does on the bench). With `camera`
    "best" the camera pupil distance is fitted too, inside camera_range_mm and with no traced ray
    vignetted ("vignetting" keeps the least-vignetting distance); with `criterion` "worst" the
    summed fit is then refined to the smallest worst-field spot (minimax). A placement the design
    search recorded for this camera seeds the fits too; the better result is kept. `pupil` and
    `weights` are facility_spots'. `on_trace(n)` hears of every placement traced (n so far); an
    exception from it ends the fit."""
    if camera not in CAMERA_PLACEMENTS:
        raise RetinaError(f"camera placement must be one of {CAMERA_PLACEMENTS}, got {camera!r}")
    if criterion not in FOCUS_CRITERIA:
        raise RetinaError(f"focus criterion must be one of {FOCUS_CRITERIA}, got {criterion!r}")
    catalog = catalog or load_catalog()

    count = [0]

    def spots(shift: float, camera_shift: float = 0.0) -> SpotDiagram:
        count[0] += 1
        if on_trace is not None:
            on_trace(count[0])
        model = build_facility(design, objective_mm, fnum, catalog, shift, camera_shift)
        return facility_spots(model, screen_mm, pupil, weights=weights)

    least_lost = spots(0.0).vignetted_fraction()

    def spot_radii(shift: float, camera_shift: float = 0.0) -> NDArray[np.float64]:
        """Per-field RMS radii squared (um^2), plus a penalty for each ray lost beyond those the
        least-vignetting placement loses."""
        try:
            found = spots(shift, camera_shift)
        except RetinaError:  # a field is lost entirely
            return np.full(len(screen_mm), VIGNETTING_PENALTY_UM2)
        extra = np.maximum(found.vignetted_fraction() - least_lost, 0.0)
        return found.polychromatic_rms_um() ** 2 + VIGNETTING_PENALTY_UM2 * extra

    def summed(x) -> float:
        return float(np.sum(spot_radii(*np.atleast_1d(x))))

    def worst(x) -> float:
        return float(np.max(spot_radii(*np.atleast_1d(x))))

    focus = minimize_scalar(
        summed, bounds=(-range_mm, range_mm), method="bounded", options={"xatol": 1e-3}
    ).x
    bounds = [(-range_mm, range_mm)]
    low, high = camera_range_mm(design, objective_mm, fnum, catalog)
    fit_camera = camera == "best" and high > low
    if fit_camera:
        bounds.append((low, high))
    starts = [np.array([focus, 0.0][: len(bounds)])]
    seed = searched_placement(design, objective_mm, fnum)
    if seed is not None:
        starts.append(np.clip(seed[: len(bounds)], *np.array(bounds).T))
    cost = worst if criterion == "worst" else summed

    def fitted(x0: NDArray[np.float64]) -> NDArray[np.float64]:
        x = x0
        if fit_camera:
            found = minimize(
                summed, x0, method="Powell", bounds=bounds, options={"xtol": 1e-3, "ftol": 1e-6}
            )
            x = found.x if found.fun < summed(x0) else x0
        elif len(starts) > 1:  # a seeded screen focus: polish it in one dimension
            found = minimize_scalar(
                summed,
                bounds=(x0[0] - 1.0, x0[0] + 1.0),
                method="bounded",
                options={"xatol": 1e-3},
            )
            x = np.array([found.x]) if found.fun < summed(x0) else x0
        if criterion == "worst":
            step = np.diag([0.3, 5.0][: len(x)])
            found = minimize(
                worst,
                x,
                method="Nelder-Mead",
                bounds=bounds,
                options={"xatol": 1e-3, "fatol": 1e-3, "initial_simplex": [x, *(x + step)]},
            )
            x = found.x if found.fun < worst(x) else x
        return x

    x = min((fitted(start) for start in starts), key=cost)
    return build_facility(design, objective_mm, fnum, catalog, *(float(v) for v in x))


def spot_table(
    model: FacilityModel,
    screen_mm: Sequence[float] = TABLE_SCREEN_MM,
    pupil: PupilSampling | None = None,
    weights: Sequence[float] | None = None,
) -> list[dict]:
    """The paper's table rows: screen height, detector height, field angle, RMS radius and the
    vignetted share of the pupil (facility_spots' `pupil` and `weights`)."""
    spots = facility_spots(model, screen_mm, pupil, weights=weights)
    detector = np.abs(spots.centroid_mm()[:, 1])
    rms = spots.polychromatic_rms_um()
    per_wavelength = spots.rms_um()
    return [
        {
            "screen_mm": float(s),
            "detector_mm": float(d),
            "field_deg": float(np.degrees(np.arctan(d / model.objective_mm))),
            "rms_um": float(r),
            "rms_um_per_wavelength": [float(v) for v in w],
            "vignetted_fraction": float(v),
        }
        for s, d, r, w, v in zip(
            screen_mm, detector, rms, per_wavelength, spots.vignetted_fraction(), strict=True
        )
    ]


def spot_png(
    model: FacilityModel,
    path: str | Path,
    screen_mm: Sequence[float] = TABLE_SCREEN_MM,
    drawn: PupilSampling | None = None,
    weights: Sequence[float] | None = None,
) -> None:
    """A spot diagram figure (one panel per screen height, colours per wavelength) as PNG: the
    rays of `drawn` (default hexapolar(12)) about the centroid, titled with the integrated RMS
    (facility_spots' default pupil and `weights`)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    integrated = facility_spots(model, screen_mm, weights=weights)
    spots = facility_spots(model, screen_mm, drawn or hexapolar(12), weights=weights)
    colours = {486.1: "tab:blue", 587.6: "tab:green", 656.3: "tab:red"}
    centroid = integrated.centroid_mm()
    rms = integrated.polychromatic_rms_um()
    figure, axes = plt.subplots(1, len(screen_mm), figsize=(3.2 * len(screen_mm), 3.9))
    axes = np.atleast_1d(axes)
    half = 1000 * max(
        float(
            np.nanmax(
                np.abs(
                    np.where(spots.valid[..., None], spots.xy_mm - centroid[:, None, None, :], 0.0)
                )
            )
        ),
        1e-3,
    )
    for i, axis in enumerate(axes):
        for j, wavelength in enumerate(spots.wavelengths_nm):
            ok = spots.valid[i, j]
            xy = 1000 * (spots.xy_mm[i, j, ok] - centroid[i])
            axis.plot(
                xy[:, 0],
                xy[:, 1],
                ".",
                ms=1.5,
                color=colours.get(wavelength, "k"),
                label=f"{wavelength:g} nm",
            )
        axis.set_xlim(-half, half)
        axis.set_ylim(-half, half)
        axis.set_aspect("equal")
        axis.set_title(f"screen {screen_mm[i]:g} mm\nRMS {rms[i]:.1f} um", fontsize=9)
        axis.set_xlabel("x [um]")
    axes[0].set_ylabel("y [um]")
    axes[0].legend(fontsize=7, loc="upper left")
    figure.suptitle(f"{model.design.name}: {model.objective_mm:g} mm objective at f/{model.fnum:g}")
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)
    plt.close(figure)
