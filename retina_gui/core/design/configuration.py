"""A facility configuration: relay and collimator lens systems, the camera, and what they give.

A lens is either a catalogue part, which enters as its real prescription (surfaces, glasses and
vertex thicknesses at 587.6 nm), or a thin lens of a typed focal length; the gaps between lenses
run from one lens's last vertex to the next one's first, as in the design files. Each system
reduces to its equivalent thick lens by ABCD matrices (section 4.3); the camera's short-side FoV
sets the magnification (section 4.1); the configuration is checked against the gap, length and
vignetting constraints at the optimal s_cam (section 4.2); the paraxial distances hold between
principal planes, and the stage targets are the systems' first vertices, where the ray tracer's
facility model (`design.facility.build_facility`) places them. A collimator-only facility (no
relay lenses) puts the screen in the collimator's front focal plane. Rail positions are in mm from
the screen, increasing towards the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hardware.base import FacilityOptics, HardwareError, field_of_view_deg, pixel_ifov_arcsec
from hardware.config import resource_file
from hardware.coverage import (
    facility_margin_mm,
    filled_height_mm,
    paraxial_coverage,
    tolerance_margin_mm,
)
from retina_gui.core.design.catalog import LensCatalog, load_catalog
from retina_gui.core.design.facility import (
    IDEAL_PREFIX,
    FacilityDesign,
    LensGroup,
    group_equivalent,
    group_surfaces,
    load_design,
)
from retina_gui.core.design.facility import FacilityModel as TracedFacility
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import DEFAULT_LIMITS, FacilityLimits, evaluate_design
from retina_gui.core.preliminary.lens_systems import (
    EquivalentLens,
    free_space,
    stage_positions,
    thin_lens,
)
from retina_gui.core.preliminary.paraxial import (
    SCREEN_HEIGHT_MM,
    paraxial_layout,
    single_lens_fov_deg,
)
from retina_gui.core.preliminary.paraxial import magnification as magnification_for
from retina_gui.core.preliminary.vignetting import cast_extremal_rays


@dataclass(frozen=True)
class LensElement:
    """One lens of a system: a catalogue `part` (its prescription decides; `catalog_element`
    fills `focal_mm` and `radius_mm` from it), or without a part a thin lens of `focal_mm`."""

    focal_mm: float
    radius_mm: float
    part: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.focal_mm) and self.focal_mm != 0):
            raise RetinaError(
                f"a lens's focal length must be a non-zero number of mm, got {self.focal_mm}"
            )
        if not (math.isfinite(self.radius_mm) and self.radius_mm > 0):
            raise RetinaError(f"a lens's radius must be > 0 mm, got {self.radius_mm}")

    @property
    def traced_part(self) -> str:
        """The part the design module reads: the catalogue part, or an ideal lens of focal_mm."""
        return self.part or f"{IDEAL_PREFIX}{float(self.focal_mm)!r}"


def catalog_element(part: str, catalog: LensCatalog | None = None) -> LensElement:
    """A catalogue part (':R' reversed) with its prescription's paraxial EFL at 587.6 nm and its
    smallest clear semi-diameter (the tracer's aperture of the lens)."""
    group = LensGroup((part.strip(),))
    catalog = catalog or load_catalog()
    surfaces = group_surfaces(group, catalog)
    focal = float(group_equivalent(group, catalog).focal_mm)
    return LensElement(focal, min(s.semi_diameter_mm for s in surfaces), part.strip())


@dataclass(frozen=True)
class LensSystem:
    """Lenses in light order with the vertex-to-vertex air gaps between them (one fewer)."""

    lenses: tuple[LensElement, ...]
    gaps_mm: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.lenses and len(self.gaps_mm) != len(self.lenses) - 1:
            raise RetinaError(
                f"a lens system of {len(self.lenses)} lenses needs {len(self.lenses) - 1} gaps, "
                f"got {len(self.gaps_mm)}"
            )
        if any(g < 0 for g in self.gaps_mm):
            raise RetinaError(f"lens gaps must be >= 0 mm, got {self.gaps_mm}")

    @classmethod
    def single(cls, focal_mm: float, radius_mm: float, part: str = "") -> LensSystem:
        return cls((LensElement(focal_mm, radius_mm, part),))

    @property
    def all_catalogue(self) -> bool:
        """Every lens is a catalogue part (the system can be ray traced as built)."""
        return bool(self.lenses) and all(lens.part for lens in self.lenses)

    def catalog(self, catalog: LensCatalog | None = None) -> LensCatalog:
        """`catalog`, else the bundled one when a lens is a catalogue part (read only then)."""
        if catalog is not None:
            return catalog
        return load_catalog() if any(lens.part for lens in self.lenses) else LensCatalog({}, {})

    def group(self) -> LensGroup:
        """The system as the design module's lens group (thin lenses as ideal lenses)."""
        if not self.lenses:
            raise RetinaError("the lens system is empty: add at least one lens")
        return LensGroup(tuple(lens.traced_part for lens in self.lenses), self.gaps_mm)

    def equivalent(self, catalog: LensCatalog | None = None) -> EquivalentLens:
        """Equivalent thick lens: ABCD through every real surface and thin lens (section 4.3)."""
        return group_equivalent(self.group(), self.catalog(catalog))

    def vertices_mm(
        self, first_vertex_mm: float, catalog: LensCatalog | None = None
    ) -> list[tuple[float, float]]:
        """(first, last) vertex of each lens on the rail when the system starts at
        `first_vertex_mm` (the two are equal for a thin lens)."""
        catalog = self.catalog(catalog)
        vertices, z = [], first_vertex_mm
        for number, lens in enumerate(self.lenses):
            surfaces = group_surfaces(LensGroup((lens.traced_part,)), catalog, z)
            vertices.append((surfaces[0].z_mm, surfaces[-1].z_mm))
            z = surfaces[-1].z_mm + (self.gaps_mm[number] if number < len(self.gaps_mm) else 0.0)
        return vertices

    @property
    def radius_mm(self) -> float:
        """The system's clear radius: its smallest lens (a ray must pass every one)."""
        return min(lens.radius_mm for lens in self.lenses)


@dataclass(frozen=True)
class CameraSpec:
    """The camera on the bench: objective focal length, sensor short side, pixel pitch, F#."""

    name: str
    focal_mm: float
    sensor_height_mm: float
    pixel_pitch_mm: float
    f_number: float
    sensor_width_mm: float | None = None  # None: the coverage counts the short side only

    def __post_init__(self) -> None:
        for key in ("focal_mm", "sensor_height_mm", "pixel_pitch_mm", "f_number"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise RetinaError(f"camera {key} must be a positive number, got {value!r}")
        width = self.sensor_width_mm
        if width is not None and not (np.isfinite(width) and width > 0):
            raise RetinaError(f"camera sensor_width_mm must be a positive number, got {width!r}")

    @property
    def fov_deg(self) -> float:
        """Full FoV across the sensor's short side, which the screen's short side fills."""
        return field_of_view_deg(self.sensor_height_mm, self.focal_mm)

    @property
    def pupil_mm(self) -> float:
        return self.focal_mm / self.f_number

    @property
    def ifov_arcsec(self) -> float:
        """Angular size of one camera pixel."""
        return pixel_ifov_arcsec(self.pixel_pitch_mm, self.focal_mm)


@dataclass(frozen=True)
class FacilityConfig:
    """What the lens configuration holds: both lens systems, the camera and the facility limits."""

    relay: LensSystem
    collimator: LensSystem
    camera: CameraSpec
    limits: FacilityLimits = DEFAULT_LIMITS
    screen_height_mm: float = SCREEN_HEIGHT_MM
    # mm the screen's image overfills the sensor by on each side (0: the paper's exact fill)
    coverage_margin_mm: float = 0.0
    screen_width_mm: float | None = None  # None: the coverage counts the short side only

    @property
    def has_relay(self) -> bool:
        return bool(self.relay.lenses)

    @property
    def filled_height_mm(self) -> float:
        """The screen height whose image fills the sensor's short side (section 4.1)."""
        try:
            return filled_height_mm(self.screen_height_mm, self.coverage_margin_mm)
        except HardwareError as error:
            raise RetinaError(str(error)) from None

    def traced_design(self, name: str = "lens configuration") -> FacilityDesign:
        """The configuration as a design of the ray tracer (thin lenses as ideal lenses)."""
        if not self.has_relay:
            raise RetinaError("the ray-traced facility needs a relay: add a relay lens")
        return FacilityDesign(
            name=name,
            relay=self.relay.group(),
            collimator=self.collimator.group(),
            sensor_height_mm=self.camera.sensor_height_mm,
            screen_height_mm=self.screen_height_mm,
        )


def config_from_design(
    design: FacilityDesign, camera: CameraSpec, catalog: LensCatalog | None = None
) -> FacilityConfig:
    """A design file's lens groups (catalogue parts, or IDEAL:<focal> thin lenses) with a camera."""
    catalog = catalog or load_catalog()
    systems = [
        LensSystem(tuple(catalog_element(part, catalog) for part in group.parts), group.gaps_mm)
        for group in (design.relay, design.collimator)
    ]
    return FacilityConfig(systems[0], systems[1], camera)


@dataclass(frozen=True)
class DesignReport:
    """What a configuration gives: equivalent lenses, magnification, stage targets, s_cam, L%max."""

    relay: EquivalentLens | None
    collimator: EquivalentLens
    fov_deg: float
    magnification: float
    stage_targets_mm: dict[str, float]  # screen, relay and collimator first vertex, camera pupil
    principal_planes_mm: dict[str, tuple[float, float]]  # front, back, rail positions
    camera_distance_mm: float  # s_cam, pupil to the collimator's back principal plane
    lens_usage_pct: float  # L%max
    collimator_ray_height_mm: float
    relay_ray_height_mm: float | None
    violations: list[str] = field(default_factory=list)
    camera_shift_mm: float = 0.0  # camera pupil moved from the least-vignetting s_cam
    focus_shift_mm: float = 0.0  # lenses and camera moved from the screen by the traced focus
    coverage_margin_mm: float = 0.0  # the margin the magnification keeps, mm on the screen
    tolerance_margin_mm: float = 0.0  # the mounting tolerance budget's worst case, mm
    coverage: float = 1.0  # share of the sensor seeing the screen at the nominal placement
    coverage_under_tolerances: float = 1.0  # ... with the budget's worst case applied

    @property
    def vignetted(self) -> bool:
        return "vignetting" in self.violations

    def principal_offsets_mm(self) -> dict[str, tuple[float, float]]:
        """Each lens system's (front, back) principal planes from its stage target (mm)."""
        return {
            role: (front - self.stage_targets_mm[role], back - self.stage_targets_mm[role])
            for role, (front, back) in self.principal_planes_mm.items()
        }

    def coverage_text(self) -> str:
        """The sensor coverage in one line (the lens and alignment panels show it)."""
        return (
            f"sensor sees the screen: {100 * self.coverage:.1f} % at the nominal placement, "
            f"{100 * self.coverage_under_tolerances:.1f} % under the mounting tolerance budget "
            f"(margin {self.coverage_margin_mm:.2f} mm each side; the budget needs "
            f"{self.tolerance_margin_mm:.2f} mm)"
        )

    @property
    def total_length_mm(self) -> float:
        """Screen to the collimator's front principal plane (the paraxial s_sc)."""
        return self.principal_planes_mm["collimator"][0] - self.stage_targets_mm["screen"]


def _scalar(value) -> float:
    return float(np.asarray(value))


def _principal_planes(lens: EquivalentLens, first_vertex_mm: float) -> tuple[float, float]:
    """Rail positions of the front and back principal planes of a system placed on the rail."""
    last_vertex = first_vertex_mm + _scalar(lens.length_mm)
    return (
        first_vertex_mm + _scalar(lens.front_principal_mm),
        last_vertex + _scalar(lens.back_principal_mm),
    )


def _converging(name: str, system: LensSystem, catalog: LensCatalog | None) -> EquivalentLens:
    lens = system.equivalent(catalog)
    if _scalar(lens.focal_mm) <= 0:
        raise RetinaError(
            f"the {name} system diverges (f = {_scalar(lens.focal_mm):.1f} mm); it must converge"
        )
    return lens


def evaluate(config: FacilityConfig, catalog: LensCatalog | None = None) -> DesignReport:
    """The configuration's equivalent lenses, layout, stage targets and constraint check."""
    if not config.collimator.lenses:
        raise RetinaError("the collimator lens system is empty: add at least one lens")
    collimator = _converging("collimator", config.collimator, catalog)
    fov = config.camera.fov_deg
    limits = replace(
        config.limits,
        collimator_radius_mm=config.collimator.radius_mm,
        pupil_mm=config.camera.pupil_mm,
        screen_height_mm=config.filled_height_mm,
        relay_radius_mm=config.relay.radius_mm
        if config.has_relay
        else config.limits.relay_radius_mm,
    )
    if not config.has_relay:
        return _evaluate_single_lens(config, collimator, fov, limits)
    relay = _converging("relay", config.relay, catalog)
    found = evaluate_design(relay.focal_mm, collimator.focal_mm, fov, limits)
    s_cam = _scalar(found.rays.camera_distance_mm)
    positions = stage_positions(
        relay, collimator, fov, config.filled_height_mm, camera_distance_mm=s_cam
    )
    relay_vertex = _scalar(positions.relay_first_vertex_mm)
    collimator_vertex = _scalar(positions.collimator_first_vertex_mm)
    planes = {
        "relay": _principal_planes(relay, relay_vertex),
        "collimator": _principal_planes(collimator, collimator_vertex),
    }
    magnification = _scalar(found.layout.magnification)
    return DesignReport(
        relay=relay,
        collimator=collimator,
        fov_deg=fov,
        magnification=magnification,
        stage_targets_mm={
            "screen": _scalar(positions.screen_mm),
            "relay": relay_vertex,
            "collimator": collimator_vertex,
            "camera": _scalar(positions.camera_pupil_mm),
        },
        principal_planes_mm=planes,
        camera_distance_mm=s_cam,
        lens_usage_pct=_scalar(found.rays.lens_usage_pct),
        collimator_ray_height_mm=_scalar(found.rays.collimator_ray_height_mm),
        relay_ray_height_mm=_scalar(found.rays.relay_ray_height_mm),
        violations=found.violations.names(),
        **_coverage(config, _scalar(collimator.focal_mm), magnification),
    )


def _coverage(config: FacilityConfig, f_c: float, magnification: float | None) -> dict:
    """The report's coverage fields: the sensor share that sees the screen at the nominal
    placement and under the mounting tolerance budget's worst case (hardware.coverage)."""
    camera = config.camera
    exact = None
    if magnification is not None:  # the budget at the exact-fill magnification bounds it
        exact = _scalar(magnification_for(f_c, camera.fov_deg, config.screen_height_mm))
    aspect = (camera.sensor_width_mm or camera.sensor_height_mm) / camera.sensor_height_mm
    budget = tolerance_margin_mm(f_c, exact, config.screen_height_mm, aspect)
    scale = f_c / (abs(magnification or 1.0) * camera.focal_mm)  # screen mm per sensor mm
    screen = (config.screen_width_mm, config.screen_height_mm)
    sensor = (camera.sensor_width_mm, camera.sensor_height_mm)
    return {
        "coverage_margin_mm": config.coverage_margin_mm if magnification is not None else 0.0,
        "tolerance_margin_mm": budget,
        "coverage": paraxial_coverage(screen, sensor, scale),
        "coverage_under_tolerances": paraxial_coverage(screen, sensor, scale, budget),
    }


def with_camera_shift(
    config: FacilityConfig, report: DesignReport, camera_shift_mm: float
) -> DesignReport:
    """The report of `config` with the camera pupil moved `camera_shift_mm` from its
    least-vignetting distance (as the tracer's focus_facility(camera="best") fits it, inside
    camera_range_mm): its stage target, s_cam, and the extremal-ray heights and L%max there."""
    s_cam = report.camera_distance_mm + camera_shift_mm - report.camera_shift_mm
    f_c = _scalar(report.collimator.focal_mm)
    relay = ()
    if report.relay is not None:
        layout = paraxial_layout(
            report.relay.focal_mm, f_c, report.fov_deg, config.filled_height_mm
        )
        relay = (_scalar(layout.relay_to_image_mm), config.relay.radius_mm)
    rays = cast_extremal_rays(
        report.fov_deg,
        config.camera.pupil_mm,
        f_c,
        config.collimator.radius_mm,
        *relay,
        camera_distance_mm=s_cam,
    )
    targets = dict(report.stage_targets_mm)
    targets["camera"] += camera_shift_mm - report.camera_shift_mm
    return replace(
        report,
        stage_targets_mm=targets,
        camera_distance_mm=s_cam,
        camera_shift_mm=camera_shift_mm,
        lens_usage_pct=_scalar(rays.lens_usage_pct),
        collimator_ray_height_mm=_scalar(rays.collimator_ray_height_mm),
        relay_ray_height_mm=_scalar(rays.relay_ray_height_mm) if relay else None,
    )


def with_focus_shift(report: DesignReport, focus_shift_mm: float) -> DesignReport:
    """The report with the screen focused as the ray tracer focuses it (focus_facility's
    screen_shift_mm: the lenses and the camera moved that far from the screen, which stays)."""
    change = focus_shift_mm - report.focus_shift_mm
    targets = {
        role: z + (change if role != "screen" else 0.0)
        for role, z in report.stage_targets_mm.items()
    }
    planes = {
        role: (front + change, back + change)
        for role, (front, back) in report.principal_planes_mm.items()
    }
    return replace(
        report,
        stage_targets_mm=targets,
        principal_planes_mm=planes,
        focus_shift_mm=float(focus_shift_mm),
    )


def _evaluate_single_lens(
    config: FacilityConfig, collimator: EquivalentLens, fov: float, limits: FacilityLimits
) -> DesignReport:
    """Collimator only: screen in the front focal plane; the screen must fill the FoV itself."""
    f_c = _scalar(collimator.focal_mm)
    rays = cast_extremal_rays(fov, limits.pupil_mm, f_c, limits.collimator_radius_mm)
    # the screen (at 0) sits one focal length before the front principal plane
    vertex = f_c - _scalar(collimator.front_principal_mm)
    front, back = _principal_planes(collimator, vertex)
    s_cam = _scalar(rays.camera_distance_mm)
    served = _scalar(single_lens_fov_deg(f_c, config.screen_height_mm))
    violations = ["vignetting"] if bool(np.any(rays.vignetted)) else []
    if front > limits.rail_max_mm:
        violations.insert(0, "length")
    if not np.isclose(served, fov, rtol=0.02):
        violations.append("fov_mismatch")
    return DesignReport(
        relay=None,
        collimator=collimator,
        fov_deg=fov,
        magnification=float(np.tan(np.radians(fov) / 2) / np.tan(np.radians(served) / 2)),
        stage_targets_mm={"screen": 0.0, "collimator": vertex, "camera": back + s_cam},
        principal_planes_mm={"collimator": (front, back)},
        camera_distance_mm=s_cam,
        lens_usage_pct=_scalar(rays.lens_usage_pct),
        collimator_ray_height_mm=_scalar(rays.collimator_ray_height_mm),
        relay_ray_height_mm=None,
        violations=violations,
        **_coverage(config, f_c, None),
    )


def config_from_optics(
    optics: FacilityOptics,
    camera: CameraSpec,
    screen_height_mm: float = SCREEN_HEIGHT_MM,
    screen_width_mm: float | None = None,
) -> FacilityConfig:
    """The configuration a bench profile declares: the lenses of the design it names, else each
    system as its equivalent thin lens; with the coverage margin its nominal design keeps
    (hardware.coverage)."""
    if optics.design is not None:
        named = config_from_design(load_design(resource_file("designs", optics.design)), camera)
        relay, collimator = named.relay, named.collimator
    else:
        relay = (
            LensSystem.single(optics.relay.focal_mm, optics.relay.radius_mm)
            if optics.relay is not None
            else LensSystem(())
        )
        collimator = LensSystem.single(optics.collimator.focal_mm, optics.collimator.radius_mm)
    return FacilityConfig(
        relay=relay,
        collimator=collimator,
        camera=camera,
        screen_height_mm=screen_height_mm,
        coverage_margin_mm=facility_margin_mm(
            optics,
            (camera.sensor_width_mm or camera.sensor_height_mm) / camera.sensor_height_mm,
            screen_height_mm,
        ),
        screen_width_mm=screen_width_mm,
    )


def extremal_rays_mm(config: FacilityConfig, report: DesignReport) -> np.ndarray:
    """The four extremal rays (pupil edge x field edge) cast back from the camera pupil.

    Returns (4, K, 2) polylines of (rail position, height) from the pupil through the collimator
    (and relay) to the screen plane, each system as its equivalent lens: a ray keeps its height
    from the back to the front principal plane.
    """
    half = np.tan(np.radians(report.fov_deg) / 2)
    h = config.camera.pupil_mm / 2
    rays = np.array([[-h, -h, h, h], [-half, half, -half, half]])  # (y, forward slope) columns
    z = report.stage_targets_mm["camera"]
    points = [rays[0]]
    planes = [z]
    systems = [("collimator", report.collimator)]
    if report.relay is not None:
        systems.append(("relay", report.relay))
    for name, lens in systems:
        front, back = report.principal_planes_mm[name]
        rays = free_space(back - z) @ rays  # backwards: a negative distance
        points.append(rays[0])
        rays = thin_lens(-_scalar(lens.focal_mm)) @ rays  # the inverse of the lens
        points.append(rays[0])
        planes += [back, front]
        z = front
    rays = free_space(report.stage_targets_mm["screen"] - z) @ rays
    points.append(rays[0])
    planes.append(report.stage_targets_mm["screen"])
    heights = np.stack(points, axis=1)  # (4, K)
    return np.stack([np.broadcast_to(np.asarray(planes), heights.shape), heights], axis=-1)


def traced_coverage(model: TracedFacility, sensor_aspect: float = 4 / 3) -> dict[str, float]:
    """The sensor coverage of a ray-traced facility placement (its screen's short side fills
    the design's sensor_height_mm exactly): the mounting tolerance budget's worst case and the
    share of the sensor's short side that still sees the screen under it."""
    design = model.design
    height = design.screen_height_mm
    budget = tolerance_margin_mm(
        model.collimator_focal_mm, model.magnification, height, sensor_aspect
    )
    return {
        "tolerance_margin_mm": budget,
        "sensor_coverage_under_tolerances": paraxial_coverage(
            (None, height), (None, height), 1.0, budget
        ),
    }
