"""The simulated bench's optics traced from a design: hardware.twin_optics, implemented.

A design is placed for the camera (build_facility: each group's first vertex where the paraxial
model puts it, the pupil at the least-vignetting distance). For a pose, every lens element is a
rigid body (its stage carrier's error composed with its own in the lens tube), traced by moving
the rays into its frame and back, as optical design programs do with coordinate breaks. On a grid
over the screen the chief ray of each point is aimed at the camera pupil's centre (Newton steps,
finite-difference Jacobian); on a coarser grid a pupil bundle in three wavelengths gives the RMS
spot radius on the detector of an ideal camera lens focused at infinity (f tan of the exit
directions about their centroid) and the share of the pupil that passes every clear aperture.
Splines carry these between the grid points; the inverse map is Newton on the splines.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline

from hardware.base import LensSystemSpec
from hardware.config import resource_file
from hardware.presets import CameraPreset
from hardware.twin_optics import Mounting, TwinPose
from retina_gui import __version__
from retina_gui.core.design.analysis import FRAUNHOFER_NM, PRIMARY
from retina_gui.core.design.catalog import LensCatalog, load_catalog
from retina_gui.core.design.facility import (
    TABLE_SCREEN_MM,
    FacilityDesign,
    FacilityModel,
    build_facility,
    design_to_toml,
    element_surfaces,
    focus_facility,
    load_design,
)
from retina_gui.core.design.tracer import OpticalSystem, Rays, Surface, gauss_pupil, trace
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.paths import cache_dir

CHIEF_GRID = (25, 17)  # chief rays across the screen's width and height
BUNDLE_GRID = (9, 7)  # pupil bundles across them
GRID_REACH = 1.3  # the grids reach this far past the screen's half-size
AIM_EPS = 1e-7  # finite-difference step of the launch tangents
AIM_TOLERANCE_MM = 1e-10
AIM_PASSES = 8
BUNDLE = gauss_pupil(3, 12)  # 36 rays per wavelength: the RMS within 1 % of converged


@dataclass(frozen=True)
class _Element:
    role: str
    part: str
    system: OpticalSystem  # its surfaces, first vertex at local z = 0
    offset_mm: float  # its first vertex from its group's first vertex
    half_length_mm: float


def _rotation(tilt: tuple[float, float]) -> NDArray[np.float64]:
    """Tilt about x then about y (radians)."""
    cx, sx, cy, sy = np.cos(tilt[0]), np.sin(tilt[0]), np.cos(tilt[1]), np.sin(tilt[1])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    return ry @ rx


def _rigid(mount: Mounting, pivot_z_mm: float) -> tuple[NDArray, NDArray]:
    """(R, t) of p -> R (p - c) + c + shift, c the pivot on the axis."""
    r = _rotation(mount.tilt_rad)
    c = np.array([0.0, 0.0, pivot_z_mm])
    shift = np.array([*mount.decentre_mm, mount.axial_mm])
    return r, c - r @ c + shift


class DesignTwinOptics:
    """A design placed for one camera preset; traced_map(pose) gives the optics of a pose."""

    def __init__(
        self, design: FacilityDesign, preset: CameraPreset, catalog: LensCatalog | None = None
    ) -> None:
        self._catalog = catalog = catalog or load_catalog()
        self._design = design
        self.design = design.name
        self.preset = preset
        m = self.placed(design.screen_height_mm)
        self._elements: list[_Element] = []
        self._group_half: dict[str, float] = {}
        specs = {}
        for role, group in (("relay", design.relay), ("collimator", design.collimator)):
            lenses = element_surfaces(group, catalog, 0.0)
            for part, surfaces in zip(group.parts, lenses, strict=True):
                first = surfaces[0].z_mm
                local = tuple(_shifted(s, -first) for s in surfaces)
                half = (surfaces[-1].z_mm - first) / 2.0
                self._elements.append(_Element(role, part, OpticalSystem(local, 0), first, half))
            self._group_half[role] = lenses[-1][-1].z_mm / 2.0
            radius = min(s.semi_diameter_mm for lens in lenses for s in lens)
            focal = m.relay_focal_mm if role == "relay" else m.collimator_focal_mm
            specs[role] = LensSystemSpec(
                float(focal), float(radius), tuple(group.parts), tuple(group.gaps_mm)
            )
        self.relay, self.collimator = specs["relay"], specs["collimator"]
        self.design_fov_deg = float(m.fov_deg)
        self.elements = tuple((e.role, e.part) for e in self._elements)
        self.wavelengths_nm = FRAUNHOFER_NM

    def _for_camera(self, screen_height_mm: float) -> FacilityDesign:
        """The design with the preset's sensor and this screen height filling its short side."""
        return replace(
            self._design,
            sensor_height_mm=self.preset.sensor_height_mm,
            screen_height_mm=float(screen_height_mm),
        )

    def placed(self, screen_height_mm: float) -> FacilityModel:
        """The design placed for the preset's camera (build_facility, the paraxial targets)."""
        design = self._for_camera(screen_height_mm)
        return build_facility(
            design, self.preset.focal_length_mm, self.preset.f_number, self._catalog
        )

    def focused(self, screen_height_mm: float) -> FacilityModel:
        """The placement with the screen focused (focus_facility, as the lens panel focuses it)
        over fields from the centre to the screen point the sensor's corner sees: the paraxial
        targets with the screen moved by the focus shift."""
        design = self._for_camera(screen_height_mm)
        p = self.preset
        corner = screen_height_mm / 2.0 * np.hypot(1.0, p.sensor_width_mm / p.sensor_height_mm)
        fields = tuple(float(f) for f in np.linspace(0.0, corner, len(TABLE_SCREEN_MM)))
        shift = focus_shift_mm(design, p, fields, self._catalog)
        return build_facility(
            design, self.preset.focal_length_mm, self.preset.f_number, self._catalog, shift
        )

    def nominal_positions_mm(self, screen_height_mm: float) -> dict[str, float]:
        """The stage targets from the screen at focus: each group's first vertex, the pupil."""
        m = self.focused(screen_height_mm)
        return {"relay": m.relay_z_mm, "collimator": m.collimator_z_mm, "camera": m.camera_z_mm}

    def check_screen(self, screen_height_mm: float, half_size_mm: tuple[float, float]) -> None:
        """ValueError when a chief ray from the edge of a screen of this half-size (mm) misses
        the lenses placed for `screen_height_mm` (a screen larger than the design's field)."""
        pose = TwinPose(self.nominal_positions_mm(screen_height_mm))
        edge = np.array([[1, 1], [1, 0], [0, 1], [-1, -1], [1, -1], [-1, 1]]) * half_size_mm
        edge *= GRID_REACH  # as far as traced_map's grids reach
        _, _, direction = self._aim(self._poses(pose), _screen_points(edge, pose), pose)
        if not np.all(np.isfinite(direction)):
            w, h = (2.0 * v for v in half_size_mm)
            raise ValueError(
                f"the chief rays from the edge of a {w:g} x {h:g} mm screen miss the lenses of "
                f"{self.design} placed for it; give the display the design was made for (its "
                "width, height and pixel pitch)"
            )

    def _paraxial(self, pose: TwinPose) -> tuple[float, float, float]:
        """The launch guess's (A, B) from the first surface to the camera pupil of the pose's
        stage positions (mounting errors left out), and that surface's z."""
        surfaces = [
            _shifted(s, pose.positions_mm[e.role] + e.offset_mm)
            for e in self._elements
            for s in e.system.surfaces
        ]
        surfaces.append(Surface(pose.positions_mm["camera"], 0.0, 1.0, "", None, (), "pupil"))
        system = OpticalSystem(tuple(surfaces), len(surfaces) - 1)
        matrix = system.paraxial_matrix(FRAUNHOFER_NM[PRIMARY])
        return float(matrix[0, 0]), float(matrix[0, 1]), surfaces[0].z_mm

    # -- tracing a pose --------------------------------------------------------------------
    def _poses(self, pose: TwinPose) -> list[tuple[NDArray, NDArray]]:
        """(R, o) per element: rail point = R local point + o."""
        if len(pose.elements) not in (0, len(self._elements)):
            raise RetinaError(
                f"a pose of {self.design} needs {len(self._elements)} element mountings, "
                f"got {len(pose.elements)}"
            )
        poses = []
        for number, element in enumerate(self._elements):
            own = pose.elements[number] if pose.elements else Mounting()
            r_e, t_e = _rigid(own, element.half_length_mm)
            group_z = pose.positions_mm[element.role]
            half = self._group_half[element.role]
            # element frame -> group frame (first vertex at 0) -> rail
            r_g, t_g = _rigid(pose.groups.get(element.role, Mounting()), half)
            t_e = t_e + np.array([0.0, 0.0, element.offset_mm])
            poses.append((r_g @ r_e, r_g @ t_e + t_g + np.array([0.0, 0.0, group_z])))
        return poses

    def _trace(self, poses, rays: Rays, clip: bool) -> Rays:
        for (r, o), element in zip(poses, self._elements, strict=True):
            local = Rays((rays.position - o) @ r, rays.direction @ r, rays.wavelength, rays.valid)
            out = trace(element.system, local, self.wavelengths_nm, clip=clip)
            rays = Rays(out.position @ r.T + o, out.direction @ r.T, out.wavelength, out.valid)
        return rays

    def _pupil_hits(
        self, poses, origin: NDArray, q: NDArray, wavelength: NDArray, pose: TwinPose
    ) -> tuple[NDArray, NDArray, NDArray]:
        """Pupil-plane hits (N, 2) from the centre, exit directions (N, 3), validity (N,)."""
        direction = np.column_stack([q, np.ones(len(q))])
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        rays = Rays(origin, direction, wavelength, np.ones(len(q), dtype=bool))
        out = self._trace(poses, rays, clip=False)
        z = pose.positions_mm["camera"]
        t = (z - out.position[:, 2]) / out.direction[:, 2]
        hits = out.position[:, :2] + t[:, None] * out.direction[:, :2]
        return hits - np.asarray(pose.camera_decentre_mm), out.direction, out.valid

    def _aim(self, poses, origin: NDArray, pose: TwinPose) -> tuple[NDArray, NDArray, NDArray]:
        """Launch tangents of the chief rays (through the pupil's centre), their Jacobians
        d hit / d q (N, 2, 2) and exit directions."""
        a, b, z_first = self._paraxial(pose)
        reach = a * (z_first - origin[:, 2]) + b
        q = -(a * origin[:, :2]) / reach[:, None]
        n = len(q)
        primary = np.full(3 * n, PRIMARY, dtype=np.intp)
        three = np.concatenate([origin, origin, origin])
        for _ in range(AIM_PASSES):
            probe = np.concatenate([q, q + [AIM_EPS, 0.0], q + [0.0, AIM_EPS]])
            hits, direction, _ = self._pupil_hits(poses, three, probe, primary, pose)
            at = hits[:n]
            jac = np.stack([(hits[n : 2 * n] - at), (hits[2 * n :] - at)], axis=2) / AIM_EPS
            if np.nanmax(np.abs(at)) < AIM_TOLERANCE_MM:
                break
            q = q - np.linalg.solve(jac, at[..., None])[..., 0]
        return q, jac, direction[:n]

    def traced_map(self, pose: TwinPose, half_size_mm: tuple[float, float]) -> TracedDesignMap:
        """The optics of `pose` over a screen of this half-size (mm)."""
        poses = self._poses(pose)
        u, v = (
            np.linspace(-GRID_REACH * h, GRID_REACH * h, count)
            for h, count in zip(half_size_mm, CHIEF_GRID, strict=True)
        )
        grid = np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)
        _, _, direction = self._aim(poses, _screen_points(grid, pose), pose)
        if not np.all(np.isfinite(direction)):
            raise ValueError(
                f"chief rays of the screen miss the lenses of {self.design} at these stage "
                "positions; bring the stages back towards their targets"
            )
        los = -direction[:, :2] / direction[:, 2:3]
        bu, bv = (
            np.linspace(-GRID_REACH * h, GRID_REACH * h, count)
            for h, count in zip(half_size_mm, BUNDLE_GRID, strict=True)
        )
        coarse = np.stack(np.meshgrid(bu, bv, indexing="ij"), axis=-1).reshape(-1, 2)
        spot, share = self._bundles(poses, _screen_points(coarse, pose), pose)
        shape = (len(bu), len(bv))
        return TracedDesignMap(
            u, v, los.reshape(len(u), len(v), 2), bu, bv, spot.reshape(shape), share.reshape(shape)
        )

    def _bundles(self, poses, origin: NDArray, pose: TwinPose) -> tuple[NDArray, NDArray]:
        """RMS spot radius (mm on the detector) and transmitted pupil share of each point."""
        q0, jac, _ = self._aim(poses, origin, pose)
        n, k, w = len(origin), len(BUNDLE.points), len(self.wavelengths_nm)
        radius = self.preset.pupil_mm / 2.0
        target = np.broadcast_to(BUNDLE.points * radius, (n, w, k, 2)).reshape(-1, 2)
        owner = np.repeat(np.arange(n), w * k)
        wavelength = np.tile(np.repeat(np.arange(w), k), n).astype(np.intp)
        inverse = np.linalg.inv(jac)[owner]
        q = q0[owner] + (inverse @ target[..., None])[..., 0]
        start = origin[owner]
        for _ in range(2):  # quasi-Newton with the chief ray's Jacobian
            hits, _, _ = self._pupil_hits(poses, start, q, wavelength, pose)
            q = q + (inverse @ (target - hits)[..., None])[..., 0]
        direction = np.column_stack([q, np.ones(len(q))])
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        rays = Rays(start, direction, wavelength, np.ones(len(q), dtype=bool))
        out = self._trace(poses, rays, clip=True)
        tangent = (out.direction[:, :2] / out.direction[:, 2:3]).reshape(n, w * k, 2)
        valid = out.valid.reshape(n, w * k)
        weight = np.tile(BUNDLE.weights, w)[None, :] * valid
        total = np.maximum(weight.sum(axis=1), 1e-300)
        tangent = np.where(valid[..., None], tangent, 0.0)
        centre = (weight[..., None] * tangent).sum(axis=1) / total[:, None]
        spread = ((tangent - centre[:, None, :]) ** 2).sum(axis=2)
        rms = self.preset.focal_length_mm * np.sqrt((weight * spread).sum(axis=1) / total)
        return rms, weight.sum(axis=1) / w


def focus_shift_mm(
    design: FacilityDesign,
    preset: CameraPreset,
    fields_mm: tuple[float, ...],
    catalog: LensCatalog,
) -> float:
    """focus_facility's screen shift for this design, camera and screen fields, remembered on
    disk (seconds to trace; the key is everything it depends on)."""
    text = repr((design_to_toml(design), sorted(asdict(preset).items()), fields_mm, __version__))
    key = hashlib.sha256(text.encode()).hexdigest()[:32]
    path = cache_dir() / "focus" / f"{key}.json"
    try:
        return float(json.loads(path.read_text())["screen_shift_mm"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    model = focus_facility(design, preset.focal_length_mm, preset.f_number, catalog, fields_mm)
    with contextlib.suppress(OSError):  # a read-only cache only costs the time again
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps({"screen_shift_mm": model.screen_shift_mm}))
    return float(model.screen_shift_mm)


def _shifted(surface: Surface, dz_mm: float) -> Surface:
    return replace(surface, z_mm=surface.z_mm + dz_mm)


def _screen_points(local: NDArray, pose: TwinPose) -> NDArray[np.float64]:
    """Rail points (N, 3) of screen-local points (mm) under the screen's pose."""
    c, s = np.cos(pose.screen_rotation_rad), np.sin(pose.screen_rotation_rad)
    x = c * local[:, 0] - s * local[:, 1] + pose.screen_decentre_mm[0]
    y = s * local[:, 0] + c * local[:, 1] + pose.screen_decentre_mm[1]
    tilt_x, tilt_y = pose.screen_tilt_rad
    z = local[:, 1] * np.tan(tilt_x) + local[:, 0] * np.tan(tilt_y)
    return np.column_stack([x, y, z])


class TracedDesignMap:
    """hardware.twin_optics.TracedMap of one pose, from its traced grids."""

    INVERSE_STEPS = 6

    def __init__(self, u, v, los, bu, bv, spot_mm, share) -> None:
        self._los = [RectBivariateSpline(u, v, los[..., i]) for i in range(2)]
        self._spot = RectBivariateSpline(bu, bv, spot_mm, kx=1, ky=1)
        self._share = RectBivariateSpline(bu, bv, share, kx=1, ky=1)
        self._box = (u[0], u[-1], v[0], v[-1])
        grid = np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)
        design = np.column_stack([los.reshape(-1, 2), np.ones(len(grid))])
        self._affine = np.linalg.lstsq(design, grid, rcond=None)[0]  # LoS -> local, (3, 2)

    def _inside(self, local: NDArray) -> NDArray[np.bool_]:
        u0, u1, v0, v1 = self._box
        return (local[:, 0] >= u0) & (local[:, 0] <= u1) & (local[:, 1] >= v0) & (local[:, 1] <= v1)

    def los(self, local_mm: NDArray) -> NDArray[np.float64]:
        local = np.asarray(local_mm, dtype=np.float64).reshape(-1, 2)
        u, v = local.T
        return np.column_stack([s.ev(u, v) for s in self._los])

    def local_mm(self, los: NDArray) -> NDArray[np.float64]:
        los = np.asarray(los, dtype=np.float64).reshape(-1, 2)
        local = np.column_stack([los, np.ones(len(los))]) @ self._affine
        for _ in range(self.INVERSE_STEPS):
            u, v = local.T
            sx, sy = self._los
            jac = np.stack(
                [
                    np.column_stack([sx.ev(u, v, dx=1), sx.ev(u, v, dy=1)]),
                    np.column_stack([sy.ev(u, v, dx=1), sy.ev(u, v, dy=1)]),
                ],
                axis=1,
            )
            miss = np.column_stack([sx.ev(u, v), sy.ev(u, v)]) - los
            step = np.linalg.solve(jac, miss[..., None])[..., 0]
            local = np.where(self._inside(local)[:, None], local - step, local)
        return local

    def spot_rms_mm(self, local_mm: NDArray) -> NDArray[np.float64]:
        u, v = np.asarray(local_mm, dtype=np.float64).reshape(-1, 2).T
        return np.maximum(self._spot.ev(u, v), 0.0)

    def transmission(self, local_mm: NDArray) -> NDArray[np.float64]:
        u, v = np.asarray(local_mm, dtype=np.float64).reshape(-1, 2).T
        return np.clip(self._share.ev(u, v), 0.0, 1.0)


def open_design_twin(design: str, preset: CameraPreset) -> DesignTwinOptics:
    """hardware.twin_optics' factory: a shipped design name or a design file path."""
    path: Path = resource_file("designs", design)
    return DesignTwinOptics(load_design(path), preset)
