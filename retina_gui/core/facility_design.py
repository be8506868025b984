"""A facility configuration: relay and collimator lens systems, the camera, and what they give.

The lens systems reduce to equivalent thick lenses (ABCD, section 4.3); the camera's short-side FoV
sets the magnification (section 4.1); the design is checked against the gap, length and vignetting
constraints at the optimal s_cam (section 4.2); stage targets put the paraxial distances between
principal planes. A collimator-only facility (no relay lenses) puts the screen in the collimator's
front focal plane. Rail positions are in mm from the screen, increasing towards the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hardware.base import FacilityOptics
from retina_gui.core.errors import RetinaError
from retina_gui.core.feasibility import DEFAULT_LIMITS, FacilityLimits, evaluate_design
from retina_gui.core.lens_systems import EquivalentLens, stage_positions, thin_lens_equivalent
from retina_gui.core.paraxial import SCREEN_HEIGHT_MM
from retina_gui.core.vignetting import cast_extremal_rays


@dataclass(frozen=True)
class LensElement:
    """One lens of a system: thin-lens focal length, clear radius, optional catalogue part."""

    focal_mm: float
    radius_mm: float
    part: str = ""


@dataclass(frozen=True)
class LensSystem:
    """Lenses in light order with the gaps between them (one fewer than lenses)."""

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

    def equivalent(self) -> EquivalentLens:
        if not self.lenses:
            raise RetinaError("the lens system is empty: add at least one lens")
        return thin_lens_equivalent([lens.focal_mm for lens in self.lenses], list(self.gaps_mm))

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

    def __post_init__(self) -> None:
        for key in ("focal_mm", "sensor_height_mm", "pixel_pitch_mm", "f_number"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise RetinaError(f"camera {key} must be a positive number, got {value!r}")

    @property
    def fov_deg(self) -> float:
        """Full FoV across the sensor's short side, which the screen's short side fills."""
        return float(np.degrees(2 * np.arctan(self.sensor_height_mm / (2 * self.focal_mm))))

    @property
    def pupil_mm(self) -> float:
        return self.focal_mm / self.f_number

    @property
    def ifov_arcsec(self) -> float:
        """Angular size of one camera pixel."""
        return float(np.degrees(self.pixel_pitch_mm / self.focal_mm) * 3600)


@dataclass(frozen=True)
class FacilityDesign:
    relay: LensSystem
    collimator: LensSystem
    camera: CameraSpec
    limits: FacilityLimits = DEFAULT_LIMITS
    screen_height_mm: float = SCREEN_HEIGHT_MM

    @property
    def has_relay(self) -> bool:
        return bool(self.relay.lenses)


@dataclass(frozen=True)
class DesignReport:
    """What a design gives: equivalent lenses, magnification, stage targets, s_cam, L%max."""

    relay: EquivalentLens | None
    collimator: EquivalentLens
    fov_deg: float
    magnification: float
    stage_targets_mm: dict[str, float]  # screen, relay, collimator, camera (pupil)
    principal_planes_mm: dict[str, tuple[float, float]]  # front, back, rail positions
    camera_distance_mm: float  # s_cam, pupil to the collimator's back principal plane
    lens_usage_pct: float  # L%max
    collimator_ray_height_mm: float
    relay_ray_height_mm: float | None
    violations: list[str] = field(default_factory=list)

    @property
    def vignetted(self) -> bool:
        return "vignetting" in self.violations

    @property
    def total_length_mm(self) -> float:
        return self.stage_targets_mm["collimator"] - self.stage_targets_mm["screen"]


def _scalar(value) -> float:
    return float(np.asarray(value))


def evaluate(design: FacilityDesign) -> DesignReport:
    """The design's equivalent lenses, layout, stage targets and constraint check."""
    collimator = design.collimator.equivalent()
    f_c = _scalar(collimator.focal_mm)
    fov = design.camera.fov_deg
    limits = replace(
        design.limits,
        collimator_radius_mm=design.collimator.radius_mm,
        pupil_mm=design.camera.pupil_mm,
        screen_height_mm=design.screen_height_mm,
        relay_radius_mm=design.relay.radius_mm
        if design.has_relay
        else design.limits.relay_radius_mm,
    )
    if f_c <= 0:
        raise RetinaError(f"the collimator system diverges (f = {f_c:.1f} mm); it must converge")
    if not design.has_relay:
        return _evaluate_single_lens(design, collimator, fov, limits)
    relay = design.relay.equivalent()
    f_r = _scalar(relay.focal_mm)
    if f_r <= 0:
        raise RetinaError(f"the relay system diverges (f = {f_r:.1f} mm); it must converge")
    found = evaluate_design(f_r, f_c, fov, limits)
    positions = stage_positions(relay, collimator, fov, design.screen_height_mm)
    relay_front = _scalar(positions.relay_first_vertex_mm + relay.front_principal_mm)
    relay_back = _scalar(
        positions.relay_first_vertex_mm + relay.length_mm + relay.back_principal_mm
    )
    collimator_front = _scalar(positions.collimator_first_vertex_mm + collimator.front_principal_mm)
    collimator_back = _scalar(positions.collimator_last_vertex_mm + collimator.back_principal_mm)
    s_cam = _scalar(found.rays.camera_distance_mm)
    return DesignReport(
        relay=relay,
        collimator=collimator,
        fov_deg=fov,
        magnification=_scalar(found.layout.magnification),
        stage_targets_mm={
            "screen": _scalar(positions.screen_mm),
            "relay": relay_front,
            "collimator": collimator_front,
            "camera": collimator_back + s_cam,
        },
        principal_planes_mm={
            "relay": (relay_front, relay_back),
            "collimator": (collimator_front, collimator_back),
        },
        camera_distance_mm=s_cam,
        lens_usage_pct=_scalar(found.rays.lens_usage_pct),
        collimator_ray_height_mm=_scalar(found.rays.collimator_ray_height_mm),
        relay_ray_height_mm=_scalar(found.rays.relay_ray_height_mm),
        violations=found.violations.names(),
    )


def _evaluate_single_lens(
    design: FacilityDesign, collimator: EquivalentLens, fov: float, limits: FacilityLimits
) -> DesignReport:
    """Collimator only: screen in the front focal plane; the screen must fill the FoV itself."""
    f_c = _scalar(collimator.focal_mm)
    rays = cast_extremal_rays(fov, limits.pupil_mm, f_c, limits.collimator_radius_mm)
    front = f_c  # the screen (at 0) sits one focal length before the front principal plane
    back = front + _scalar(collimator.back_principal_mm - collimator.front_principal_mm)
    back += _scalar(collimator.length_mm)
    s_cam = _scalar(rays.camera_distance_mm)
    served = np.degrees(2 * np.arctan(design.screen_height_mm / (2 * f_c)))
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
        stage_targets_mm={"screen": 0.0, "collimator": front, "camera": back + s_cam},
        principal_planes_mm={"collimator": (front, back)},
        camera_distance_mm=s_cam,
        lens_usage_pct=_scalar(rays.lens_usage_pct),
        collimator_ray_height_mm=_scalar(rays.collimator_ray_height_mm),
        relay_ray_height_mm=None,
        violations=violations,
    )


def design_from_optics(
    optics: FacilityOptics, camera: CameraSpec, screen_height_mm: float = SCREEN_HEIGHT_MM
) -> FacilityDesign:
    """The design a bench profile declares (each system as its equivalent thin lens)."""
    relay = (
        LensSystem.single(optics.relay.focal_mm, optics.relay.radius_mm)
        if optics.relay is not None
        else LensSystem(())
    )
    return FacilityDesign(
        relay=relay,
        collimator=LensSystem.single(optics.collimator.focal_mm, optics.collimator.radius_mm),
        camera=camera,
        screen_height_mm=screen_height_mm,
    )


def extremal_rays_mm(design: FacilityDesign, report: DesignReport) -> np.ndarray:
    """The four extremal rays (pupil edge x field edge) cast back from the camera pupil.

    Returns (4, K, 2) polylines of (rail position, height) from the pupil through the collimator
    (and relay) to the screen plane, thin equivalent lenses at their principal planes.
    """
    half = np.tan(np.radians(report.fov_deg) / 2)
    h = design.camera.pupil_mm / 2
    y = np.array([-h, -h, h, h], dtype=float)
    u = np.array([-half, half, -half, half])  # forward slopes dy/dz at the pupil
    z = report.stage_targets_mm["camera"]
    points = [np.column_stack([np.full(4, z), y])]
    planes = [("collimator", _scalar(report.collimator.focal_mm))]
    if report.relay is not None:
        planes.append(("relay", _scalar(report.relay.focal_mm)))
    for name, focal in planes:
        front, back = report.principal_planes_mm[name]
        y = y - u * (z - back)
        points.append(np.column_stack([np.full(4, back), y]))
        z = front
        u = u + y / focal  # undo the thin lens: forward it gives u_after = u_before - y/f
        points.append(np.column_stack([np.full(4, front), y]))
    screen = report.stage_targets_mm["screen"]
    y = y - u * (z - screen)
    points.append(np.column_stack([np.full(4, screen), y]))
    return np.stack(points, axis=1)
