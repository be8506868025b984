"""The twin's geometry: hidden facility errors and the exact map screen pixel <-> camera pixel.

Frames (all right-handed, seen from the camera): X to the camera's right, Y down, Z from the camera
towards the screen; the rail coordinate z grows from the screen towards the camera, the direction
light travels. Chain (ARCHITECTURE.md, "The simulated bench"): screen pixel -> screen plane
(rotation, decentre, tilt) -> paraxial chief ray through the relay and the collimator (decentred,
slightly astigmatic when tilted) at their true stage positions -> exit direction, seen by the
camera as the LoS -u -> facility distortion (radial + tangential) -> thermal LoS drift -> camera
boresight rotation -> camera projection with the camera's true intrinsics and distortion.
The hidden parameters stay on private attributes; only hardware.sim.truth reads them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import cv2
import numpy as np

from hardware.base import CENTRING_ROLES, FacilityOptics, HardwareError
from hardware.presets import CameraPreset
from hardware.sim import optics
from hardware.twin_optics import Mounting, TracedMap, TwinPose

ARCSEC = np.pi / (180.0 * 3600.0)
REFRACTIVE_INDEX = 1.5  # of the equivalent thin lenses, for their tilt astigmatism
# unit-disc samples of the camera pupil (a sunflower: even coverage, deterministic)
_SAMPLE = np.arange(96) + 0.5
PUPIL_SAMPLES = (
    np.column_stack([np.cos(_SAMPLE * 2.39996323), np.sin(_SAMPLE * 2.39996323)])
    * np.sqrt(_SAMPLE / 96)[:, None]
)
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
MAX_ELEMENTS = 8  # lens elements whose mounting errors a seed draws (relay and collimator)


@dataclass(frozen=True)
class ErrorScales:
    """Sizes of the hidden errors (each drawn uniformly in +-scale unless said otherwise)."""

    screen_rotation_deg: float = 1.0
    decentre_mm: float = 0.5
    tilt_deg: float = 0.5
    placement_mm: float = 0.3
    distortion_k1: float = 2e-3  # |k1| drawn in [0.5, 1] x scale, either sign; k2 in +-scale/20
    distortion_p: float = 3e-4
    thermal_arcsec_per_c: float = 4.0
    intrinsics_scale: float = 1e-5  # relative focal-length residual of the true camera
    intrinsics_centre_px: float = 0.03
    gamma: float = 0.05  # true display gamma = nominal +- [0.4, 1] x this
    ripple_arcsec: float = 0.5  # amplitude of each mid-spatial-frequency distortion wave
    emission_rms: float = 0.03  # OLED pixel-to-pixel emission non-uniformity (relative)
    jitter_arcsec: float = 0.6  # per-axis RMS of the common LoS shift of a frame
    spot_jitter_arcsec: float = 0.1  # per-axis RMS of each spot's own shift in a frame
    # each lens element in its tube (traced twins): decentre, tilt and spacing (axial) errors
    element_decentre_mm: float = 0.1
    element_tilt_deg: float = 0.1
    element_axial_mm: float = 0.1

    @classmethod
    def scaled(cls, factor: float) -> ErrorScales:
        return cls(**{f.name: getattr(cls, f.name) * factor for f in fields(cls)})


@dataclass(frozen=True)
class Ripple:
    """Mid-spatial-frequency LoS distortion: a few plane waves across the field.

    Each wave k displaces the LoS by a_k sin(2 pi w_k . rho + phi_k), rho the LoS in units of the
    reference field (the half-height of the camera FoV), with periods of 1/6 to 1/12 of the
    field height: lens surface irregularity and mount stress that no degree-5 polynomial follows.
    """

    wavevectors: np.ndarray  # (K, 2) cycles per unit of rho
    phases_rad: np.ndarray  # (K,)
    amplitudes_rad: np.ndarray  # (K, 2) LoS displacement of each wave

    WAVES = 4

    @classmethod
    def draw(cls, rng: np.random.Generator, amplitude_rad: float) -> Ripple:
        k = cls.WAVES
        # the field height is 2 units of rho: periods 2/12 .. 2/6, i.e. 3 .. 6 cycles per unit
        frequency = rng.uniform(3.0, 6.0, k)
        direction = rng.uniform(0.0, 2.0 * np.pi, (2, k))
        size = amplitude_rad * rng.uniform(0.5, 1.0, k)
        return cls(
            wavevectors=frequency[:, None] * np.column_stack(_unit(direction[0])),
            phases_rad=rng.uniform(0.0, 2.0 * np.pi, k),
            amplitudes_rad=size[:, None] * np.column_stack(_unit(direction[1])),
        )

    def displacement(self, rho: np.ndarray) -> np.ndarray:
        """LoS displacement (N, 2) rad at field positions rho (N, 2)."""
        phase = 2.0 * np.pi * (rho @ self.wavevectors.T) + self.phases_rad
        return np.sin(phase) @ self.amplitudes_rad


def _unit(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.cos(angle), np.sin(angle)


@dataclass(frozen=True)
class FacilityErrors:
    """One draw of the facility's hidden errors (the truth that calibration must discover)."""

    screen_rotation_rad: float
    screen_decentre_mm: np.ndarray  # (x, y)
    screen_tilt_rad: np.ndarray  # (about x, about y)
    relay_decentre_mm: np.ndarray
    relay_tilt_rad: np.ndarray
    collimator_decentre_mm: np.ndarray
    collimator_tilt_rad: np.ndarray
    camera_decentre_mm: np.ndarray
    camera_rotation_rad: np.ndarray  # (pitch about X, yaw about Y, roll about Z)
    placement_mm: dict[str, float]  # true element position - stage reading, per role
    distortion: np.ndarray  # (k1, k2, p1, p2) in units of the reference field
    thermal_los_rad_per_c: np.ndarray  # (x, y)
    intrinsics_residual: np.ndarray  # (dfx/fx, dfy/fy, dcx px, dcy px)
    gamma_offset: float
    ripple: Ripple
    emission_rms: float
    jitter_rad: float
    spot_jitter_rad: float
    # (MAX_ELEMENTS, 5): decentre x, y mm, tilt about x, y rad, axial mm of each lens element
    elements: np.ndarray

    @classmethod
    def nominal(cls) -> FacilityErrors:
        """No hidden errors: the twin is its nominal design (every scale 0, nothing drawn)."""
        return cls.draw(np.random.default_rng(0), ErrorScales.scaled(0.0))

    @classmethod
    def draw(cls, rng: np.random.Generator, scales: ErrorScales) -> FacilityErrors:
        def sym(scale: float, size: int | None = None) -> np.ndarray:
            return rng.uniform(-scale, scale, size)

        tilt = np.radians(scales.tilt_deg)
        k1 = rng.uniform(0.5, 1.0) * scales.distortion_k1 * rng.choice([-1.0, 1.0])
        thermal = sym(1.0, 2)
        thermal *= scales.thermal_arcsec_per_c * ARCSEC / max(np.hypot(*thermal), 0.3)
        return cls(
            screen_rotation_rad=float(np.radians(sym(scales.screen_rotation_deg))),
            screen_decentre_mm=sym(scales.decentre_mm, 2),
            screen_tilt_rad=sym(tilt, 2),
            relay_decentre_mm=sym(scales.decentre_mm, 2),
            relay_tilt_rad=sym(tilt, 2),
            collimator_decentre_mm=sym(scales.decentre_mm, 2),
            collimator_tilt_rad=sym(tilt, 2),
            camera_decentre_mm=sym(scales.decentre_mm, 2),
            camera_rotation_rad=sym(tilt, 3),
            placement_mm={
                role: float(rng.normal(0.0, scales.placement_mm / 2.5))
                for role in ("screen", "relay", "collimator", "camera")
            },
            distortion=np.array(
                [k1, sym(scales.distortion_k1 / 20), *sym(scales.distortion_p, 2)], dtype=float
            ),
            thermal_los_rad_per_c=thermal,
            intrinsics_residual=np.array(
                [*sym(scales.intrinsics_scale, 2), *sym(scales.intrinsics_centre_px, 2)]
            ),
            gamma_offset=float(rng.uniform(0.4, 1.0) * scales.gamma * rng.choice([-1.0, 1.0])),
            ripple=Ripple.draw(rng, scales.ripple_arcsec * ARCSEC),
            emission_rms=scales.emission_rms,
            jitter_rad=scales.jitter_arcsec * ARCSEC,
            spot_jitter_rad=scales.spot_jitter_arcsec * ARCSEC,
            # drawn last, so the other draws of a seed are those of a paraxial twin
            elements=rng.uniform(-1.0, 1.0, (MAX_ELEMENTS, 5))
            * np.array(
                [
                    scales.element_decentre_mm,
                    scales.element_decentre_mm,
                    np.radians(scales.element_tilt_deg),
                    np.radians(scales.element_tilt_deg),
                    scales.element_axial_mm,
                ]
            ),
        )

    def pose(self, positions_mm: dict[str, float], elements: int) -> TwinPose:
        """The traced optics' pose of these true rail positions (screen, relay, collimator,
        camera) with these errors, for a design of `elements` lens elements."""
        if elements > MAX_ELEMENTS:
            raise HardwareError(
                f"the simulated bench mounts at most {MAX_ELEMENTS} lens elements, the design "
                f"has {elements}; use a design with fewer lenses"
            )
        rail = {role: z for role, z in positions_mm.items() if role not in CENTRING_ROLES}
        screen = rail["screen"]
        groups = {
            "relay": Mounting(_pair(self.relay_decentre_mm), _pair(self.relay_tilt_rad)),
            "collimator": Mounting(
                _pair(self.collimator_decentre_mm), _pair(self.collimator_tilt_rad)
            ),
        }
        return TwinPose(
            positions_mm={role: z - screen for role, z in rail.items() if role != "screen"},
            screen_rotation_rad=self.screen_rotation_rad,
            screen_decentre_mm=_pair(self.screen_decentre_mm + mount_offset_mm(positions_mm)),
            screen_tilt_rad=_pair(self.screen_tilt_rad),
            groups=groups,
            elements=tuple(
                Mounting(_pair(row[:2]), _pair(row[2:4]), float(row[4]))
                for row in self.elements[:elements]
            ),
            camera_decentre_mm=_pair(self.camera_decentre_mm),
        )


def mount_offset_mm(positions_mm: dict[str, float]) -> np.ndarray:
    """The screen mount's lateral offset (x, y mm) among stage positions (0 without its axes)."""
    return np.array([positions_mm.get(role, 0.0) for role in CENTRING_ROLES], dtype=np.float64)


def _pair(values: np.ndarray) -> tuple[float, float]:
    return float(values[0]), float(values[1])


def undistort_points(xy_px: np.ndarray, k: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Normalised undistorted coordinates of pixels, iterated to convergence (OpenCV 4 and 5)."""
    src = np.ascontiguousarray(xy_px, dtype=np.float64).reshape(-1, 1, 2)
    if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
        out = cv2.undistortPointsIter(src, k, dist, None, None, UNDISTORT_CRITERIA)
    else:
        out = cv2.undistortPoints(src, k, dist, None, None, None, UNDISTORT_CRITERIA)
    return out.reshape(-1, 2)


def tilted_powers(focal_mm: float, tilt_rad: np.ndarray) -> tuple[float, float]:
    """Focal lengths (X, Y) of a thin lens tilted by (about x, about y) (Coddington, thin lens)."""
    n = REFRACTIVE_INDEX
    sx, sy = np.sin(tilt_rad) ** 2
    tangential, sagittal = (2 * n + 1) / (2 * n), 1 / (2 * n)
    power_x = (1 + sy * tangential + sx * sagittal) / focal_mm
    power_y = (1 + sx * tangential + sy * sagittal) / focal_mm
    return 1 / power_x, 1 / power_y


def rotation_matrix(pitch: float, yaw: float, roll: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw), *_cs(roll)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _cs(angle: float) -> tuple[float, float]:
    return float(np.cos(angle)), float(np.sin(angle))


@dataclass(frozen=True)
class FacilityState:
    """What the map depends on besides the hidden errors: true rail positions and temperature."""

    positions_mm: tuple[tuple[str, float], ...]
    celsius: float


@dataclass(frozen=True)
class DisplayGeometry:
    width: int
    height: int
    pixel_pitch_mm: float


class FacilityModel:
    """The exact geometric map of one facility state, vectorised over points.

    With `traced` (the traced optics of this state's pose, hardware.twin_optics) the screen ->
    LoS map, the spot and the vignetting are the design's real lenses'; without, the thin-lens
    chain of ARCHITECTURE.md with the seeded polynomial distortion.
    """

    def __init__(
        self,
        display: DisplayGeometry,
        optics_spec: FacilityOptics,
        camera: CameraPreset,
        errors: FacilityErrors,
        state: FacilityState,
        reference_celsius: float,
        traced: TracedMap | None = None,
    ) -> None:
        self.display, self.camera, self._errors, self.state = display, camera, errors, state
        self._traced = traced
        # the real lenses' distortion is in the traced map; the seeded one stands in for it
        self._polynomial = errors.distortion if traced is None else np.zeros(4)
        positions = dict(state.positions_mm)
        true_z = {role: z + errors.placement_mm.get(role, 0.0) for role, z in positions.items()}
        # the screen as mounted: its hidden decentre plus where its lateral mount was set
        self._screen_decentre = errors.screen_decentre_mm + mount_offset_mm(positions)
        lenses_x, lenses_y = [], []
        elements = [("collimator", optics_spec.collimator, errors.collimator_decentre_mm)]
        if optics_spec.relay is not None:
            elements.insert(0, ("relay", optics_spec.relay, errors.relay_decentre_mm))
        tilts = {"relay": errors.relay_tilt_rad, "collimator": errors.collimator_tilt_rad}
        for role, spec, decentre in elements:
            fx, fy = tilted_powers(spec.focal_mm, tilts[role])
            lenses_x.append((true_z[role], fx, decentre[0]))
            lenses_y.append((true_z[role], fy, decentre[1]))
        z0, zp = true_z["screen"], true_z["camera"]
        cam = errors.camera_decentre_mm
        self._matrix_x, self._lens_x = optics.facility_matrices(z0, lenses_x, zp, cam[0])
        self._matrix_y, self._lens_y = optics.facility_matrices(z0, lenses_y, zp, cam[1])
        self._lens_radii = [spec.radius_mm for _, spec, _ in elements]
        self._rotation = rotation_matrix(*errors.camera_rotation_rad)
        self._drift = errors.thermal_los_rad_per_c * (state.celsius - reference_celsius)
        # reference field of the facility distortion: the half-height of the camera FoV
        self._field_ref = camera.sensor_height_mm / (2.0 * camera.focal_length_mm)
        k = camera.intrinsics.camera_matrix.copy()
        dfx, dfy, dcx, dcy = errors.intrinsics_residual
        k[0, 0] *= 1 + dfx
        k[1, 1] *= 1 + dfy
        k[0, 2] += dcx
        k[1, 2] += dcy
        self._k_true, self._dist_true = k, camera.intrinsics.dist_coeffs.astype(np.float64)

    # -- screen plane ------------------------------------------------------------------------
    def _screen_local_mm(self, xy_px: np.ndarray) -> np.ndarray:
        d = self.display
        centre = np.array([(d.width - 1) / 2.0, (d.height - 1) / 2.0])
        return (xy_px - centre) * d.pixel_pitch_mm

    def _local_to_facility(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = self._errors
        c, s = _cs(e.screen_rotation_rad)
        x = c * local[:, 0] - s * local[:, 1] + self._screen_decentre[0]
        y = s * local[:, 0] + c * local[:, 1] + self._screen_decentre[1]
        dz = local[:, 1] * np.tan(e.screen_tilt_rad[0]) + local[:, 0] * np.tan(e.screen_tilt_rad[1])
        return x, y, dz

    def _facility_to_local(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        e = self._errors
        c, s = _cs(e.screen_rotation_rad)
        dx, dy = x - self._screen_decentre[0], y - self._screen_decentre[1]
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)

    # -- facility distortion (in LoS space, about the facility axis) -------------------------
    def _distort(self, los: np.ndarray) -> np.ndarray:
        k1, k2, p1, p2 = self._polynomial
        rho = los / self._field_ref
        x, y = rho[:, 0], rho[:, 1]
        r2 = x * x + y * y
        radial = k1 * r2 + k2 * r2 * r2
        dx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        ripple = self._errors.ripple.displacement(rho)
        return los + self._field_ref * np.stack([dx, dy], axis=1) + ripple

    def _undistort(self, los_d: np.ndarray) -> np.ndarray:
        los = los_d.copy()
        # displacements are ~1e-3 of the field and the ripple's slope ~1e-3: converges quickly
        for _ in range(8):
            los += los_d - self._distort(los)
        return los

    # -- the whole map -----------------------------------------------------------------------
    def _paraxial_exit(self, xy_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Thin-lens LoS (undistorted) and the exit-bundle vergence (1/mm) of screen points."""
        x, y, dz = self._local_to_facility(self._screen_local_mm(xy_px))
        ux, vx = optics.chief_ray_exit(self._matrix_x, x, dz)
        uy, vy = optics.chief_ray_exit(self._matrix_y, y, dz)
        return -np.stack([ux, uy], axis=1), np.sqrt((vx * vx + vy * vy) / 2.0)

    def screen_to_exit(self, xy_px: np.ndarray) -> np.ndarray:
        """Facility LoS of screen points (before drift and camera rotation)."""
        if self._traced is not None:
            return self._distort(self._traced.los(self._screen_local_mm(xy_px)))
        return self._distort(self._paraxial_exit(xy_px)[0])

    def screen_to_camera_los(self, xy_px: np.ndarray) -> np.ndarray:
        """True LoS in the camera frame, (N, 3) with third component 1."""
        los = self.screen_to_exit(xy_px) + self._drift
        rays = np.column_stack([los, np.ones(len(los))]) @ self._rotation.T
        return rays / rays[:, 2:3]

    def screen_to_camera(self, xy_px: np.ndarray) -> np.ndarray:
        rays = self.screen_to_camera_los(xy_px)
        pixels, _ = cv2.projectPoints(
            rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self._k_true, self._dist_true
        )
        return pixels.reshape(-1, 2)

    def camera_to_screen(self, xy_cam_px: np.ndarray) -> np.ndarray:
        norm = undistort_points(xy_cam_px, self._k_true, self._dist_true)
        rays = np.column_stack([norm, np.ones(len(norm))]) @ self._rotation
        los = self._undistort(rays[:, :2] / rays[:, 2:3] - self._drift)
        d = self.display
        centre = np.array([(d.width - 1) / 2.0, (d.height - 1) / 2.0])
        if self._traced is not None:
            return self._traced.local_mm(los) / d.pixel_pitch_mm + centre
        u_exit = -los
        local = np.zeros_like(u_exit)
        for _ in range(4):  # the screen tilt makes depth depend on position: fixed point
            _, _, dz = self._local_to_facility(local)
            x = optics.exit_to_object_height(self._matrix_x, u_exit[:, 0], dz)
            y = optics.exit_to_object_height(self._matrix_y, u_exit[:, 1], dz)
            local = self._facility_to_local(x, y)
        return local / d.pixel_pitch_mm + centre

    def transmission(self, xy_px: np.ndarray) -> np.ndarray:
        """Fraction of the camera pupil each screen point's light reaches through both lenses.

        Vignetting (section 4.2): the rays from the point to pupil samples must pass every lens
        within its radius; 1 where the design keeps the beam inside the lenses.
        """
        if self._traced is not None:
            return self._traced.transmission(self._screen_local_mm(xy_px))
        x, y, dz = self._local_to_facility(self._screen_local_mm(xy_px))
        lenses = list(zip(self._lens_x, self._lens_y, self._lens_radii, strict=True))
        # rays are affine in the pupil position: a point whose chief ray plus the pupil's reach
        # stays inside every lens is not vignetted, only the others need the pupil samples
        edge = self.camera.pupil_mm / 2.0
        near_rim = np.zeros(len(x), dtype=bool)
        for lens_x, lens_y, radius in lenses:
            chief_x, rim_x = optics.ray_heights(
                self._matrix_x, lens_x, x, dz, np.array([0, edge])
            ).T
            chief_y, rim_y = optics.ray_heights(
                self._matrix_y, lens_y, y, dz, np.array([0, edge])
            ).T
            reach = np.maximum(np.abs(rim_x - chief_x), np.abs(rim_y - chief_y))
            near_rim |= np.hypot(chief_x, chief_y) + reach > radius
        fraction = np.ones(len(x))
        if np.any(near_rim):
            px, py = PUPIL_SAMPLES.T * edge
            x, y, dz = x[near_rim], y[near_rim], dz[near_rim]
            passed = np.ones((len(x), len(px)), dtype=bool)
            for lens_x, lens_y, radius in lenses:
                hx = optics.ray_heights(self._matrix_x, lens_x, x, dz, px)
                hy = optics.ray_heights(self._matrix_y, lens_y, y, dz, py)
                passed &= hx * hx + hy * hy <= radius * radius
            fraction[near_rim] = passed.mean(axis=1)
        return fraction

    def spot_sigma_px(self, xy_px: np.ndarray, xy_cam_px: np.ndarray) -> np.ndarray:
        """Gaussian sigma of the spot of screen points seen at these camera pixels: the traced
        bundle's RMS radius over sqrt(2), or the preset's field-dependent spot plus defocus."""
        cam = self.camera
        if self._traced is not None:
            rms_mm = self._traced.spot_rms_mm(self._screen_local_mm(xy_px))
            return rms_mm / np.sqrt(2.0) / cam.pixel_pitch_mm
        _, vergence = self._paraxial_exit(xy_px)
        centre = cam.intrinsics.camera_matrix[:2, 2]
        field_mm = np.hypot(*(xy_cam_px - centre).T) * cam.pixel_pitch_mm
        rms_mm = np.interp(field_mm, cam.spot_field_mm, cam.spot_rms_radius_um) * 1e-3
        # a defocused bundle fills a disc of radius f_cam |vergence| D/2; its per-axis sigma is r/2
        defocus_mm = cam.focal_length_mm * np.abs(vergence) * cam.pupil_mm / 4.0
        return np.sqrt(rms_mm**2 / 2.0 + defocus_mm**2) / cam.pixel_pitch_mm
