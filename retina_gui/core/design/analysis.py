"""Spot diagrams, RMS spot radii, focus, field curvature and distortion (paper section 4.3).

An object is either at infinity (fields are angles in degrees, along y) or at a finite plane
(fields are heights in mm, along y). Rays are aimed at a hexapolar grid on the stop surface.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from retina_gui.core.design.tracer import OpticalSystem, Rays, aim_rays, hexapolar, launch, trace
from retina_gui.core.errors import RetinaError

FRAUNHOFER_NM = (486.1, 587.6, 656.3)  # F, d, C lines: the paper's blue, green, red
PRIMARY = 1  # index of the d line in FRAUNHOFER_NM


@dataclass(frozen=True)
class ObjectSpec:
    """Where the light comes from: `z_mm` None for an object at infinity (fields in degrees),
    else the object plane (fields: heights in mm)."""

    fields: tuple[float, ...]
    z_mm: float | None = None

    @property
    def at_infinity(self) -> bool:
        return self.z_mm is None


def _launcher(system: OpticalSystem, obj: ObjectSpec, field: NDArray):
    """make(q) for aim_rays: q is a launch-plane position (infinity) or a pair of tangents."""
    if obj.at_infinity:
        theta = np.radians(field)
        direction = np.column_stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)])
        z0 = system.surfaces[0].z_mm - 1.0

        def make(q: NDArray):
            return np.column_stack([q, np.full(len(q), z0)]), direction

        return make
    z_obj = float(obj.z_mm)
    origin = np.column_stack([np.zeros_like(field), field, np.full(len(field), z_obj)])

    def make(q: NDArray):
        return origin, np.column_stack([q, np.ones(len(q))])

    return make


def aimed_rays(
    system: OpticalSystem,
    obj: ObjectSpec,
    pupil: NDArray[np.float64],
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
) -> tuple[Rays, tuple[int, int, int]]:
    """Launch state of the rays for every (field, wavelength, pupil sample), aimed at `pupil`
    (unit-pupil coordinates times the stop's semi-diameter), and the (fields, wavelengths,
    samples) shape they flatten."""
    n_f, n_w, n_p = len(obj.fields), len(wavelengths_nm), len(pupil)
    if n_f == 0 or n_w == 0:
        raise RetinaError("a spot diagram needs at least one field and one wavelength")
    field = np.repeat(np.asarray(obj.fields, dtype=float), n_w * n_p)
    wavelength = np.tile(np.repeat(np.arange(n_w), n_p), n_f)
    stop_radius = system.surfaces[system.stop].semi_diameter_mm
    if not np.isfinite(stop_radius):
        raise RetinaError(
            "the aperture stop needs a finite semi-diameter (set the EPD or f-number)"
        )
    targets = np.tile(pupil * stop_radius, (n_f * n_w, 1))
    make = _launcher(system, obj, field)
    if obj.at_infinity:
        guess = targets.copy()
    else:  # paraxial guess: tangent from the object point to the stop point
        distance = system.surfaces[system.stop].z_mm - obj.z_mm
        guess = (targets - np.column_stack([np.zeros_like(field), field])) / distance
    q = aim_rays(system, make, targets, wavelength, wavelengths_nm, guess)
    return launch(*make(q), wavelength), (n_f, n_w, n_p)


def trace_bundle(
    system: OpticalSystem,
    obj: ObjectSpec,
    pupil: NDArray[np.float64],
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
    clip: bool = True,
) -> tuple[Rays, tuple[int, int, int]]:
    """The aimed rays (see aimed_rays) traced through the whole system, and their shape."""
    rays, shape = aimed_rays(system, obj, pupil, wavelengths_nm)
    return trace(system, rays, wavelengths_nm, clip=clip), shape


@dataclass(frozen=True)
class SpotDiagram:
    """Ray hits on an image plane: xy_mm (fields, wavelengths, samples, 2) and validity."""

    fields: tuple[float, ...]
    wavelengths_nm: tuple[float, ...]
    xy_mm: NDArray[np.float64]
    valid: NDArray[np.bool_]
    image_z_mm: float

    def _stats(self, axes: tuple[int, ...]) -> tuple[NDArray, NDArray]:
        w = self.valid.astype(float)
        count = w.sum(axis=axes, keepdims=True)
        xy = np.where(self.valid[..., None], self.xy_mm, 0.0)
        centroid = xy.sum(axis=axes, keepdims=True) / count[..., None]
        r2 = np.sum((self.xy_mm - centroid) ** 2, axis=-1)
        ms = np.where(self.valid, r2, 0.0).sum(axis=axes, keepdims=True) / count
        return np.sqrt(ms), centroid

    def rms_um(self) -> NDArray[np.float64]:
        """RMS radius about the centroid, per field and wavelength (fields, wavelengths), um."""
        return 1000 * self._stats((2,))[0][..., 0]

    def polychromatic_rms_um(self) -> NDArray[np.float64]:
        """RMS radius of all wavelengths together about their common centroid, per field (um)."""
        return 1000 * self._stats((1, 2))[0][:, 0, 0]

    def centroid_mm(self) -> NDArray[np.float64]:
        """Polychromatic centroid per field, (fields, 2)."""
        return self._stats((1, 2))[1][:, 0, 0, :]

    def vignetted_fraction(self) -> NDArray[np.float64]:
        return 1 - self.valid.mean(axis=(1, 2))


def spot_diagram(
    system: OpticalSystem,
    obj: ObjectSpec,
    image_z_mm: float | None = None,
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
    rings: int = 12,
    focus: str = "given",
) -> SpotDiagram:
    """Spot diagram on the plane `image_z_mm` or, with `focus` "best", on the plane minimising
    the summed polychromatic RMS spot (`image_z_mm` then only seeds nothing and may be None)."""
    rays, shape = trace_bundle(system, obj, hexapolar(rings), wavelengths_nm)
    if focus == "best":
        image_z_mm = best_focus_z(rays, shape)
    elif image_z_mm is None:
        raise RetinaError("give the image plane position or use focus='best'")
    xy = rays.at_z(image_z_mm).reshape(*shape, 2)
    valid = rays.valid.reshape(shape)
    if not valid.any(axis=(1, 2)).all():
        raise RetinaError(
            "every ray of a field is vignetted: reduce the field or the aperture, or check the "
            "lens clear apertures and spacings"
        )
    return SpotDiagram(tuple(obj.fields), tuple(wavelengths_nm), xy, valid, float(image_z_mm))


def best_focus_z(rays: Rays, shape: tuple[int, int, int]) -> float:
    """The plane z minimising the sum over fields of the polychromatic RMS radius squared:
    each ray's height is h0 + dz t (t its slope), so the summed variance is quadratic in dz."""
    z0 = float(np.nanmedian(rays.position[:, 2]))
    ok = rays.valid[:, None]
    h0 = np.where(ok, rays.at_z(z0), 0.0).reshape(shape[0], -1, 2)
    slope = np.where(ok, rays.direction[:, :2] / rays.direction[:, 2:3], 0.0)
    slope = slope.reshape(shape[0], -1, 2)
    w = rays.valid.reshape(shape[0], -1, 1).astype(float)
    count = np.maximum(w.sum(axis=1, keepdims=True), 1.0)
    h0c = h0 - (h0 * w).sum(axis=1, keepdims=True) / count
    tc = slope - (slope * w).sum(axis=1, keepdims=True) / count
    num = np.nansum(w * h0c * tc)
    den = np.nansum(w * tc * tc)
    if den <= 0:
        raise RetinaError("the rays are parallel: an afocal system has no best focus")
    return z0 - num / den


def paraxial_image_z(system: OpticalSystem, wavelength_nm: float = FRAUNHOFER_NM[PRIMARY]) -> float:
    """Paraxial focus of an object at infinity: the last vertex plus the back focal length."""
    return system.surfaces[-1].z_mm + back_focal_mm(system, wavelength_nm)


def effective_focal_mm(system: OpticalSystem, wavelength_nm: float = 587.6) -> float:
    c = system.paraxial_matrix(wavelength_nm)[1, 0]
    if abs(c) < 1e-15:
        raise RetinaError("the system is afocal: it has no focal length")
    return float(-1 / c)


def back_focal_mm(system: OpticalSystem, wavelength_nm: float = 587.6) -> float:
    """Last vertex to paraxial focus for collimated light."""
    m = system.paraxial_matrix(wavelength_nm)
    return float(-m[0, 0] / m[1, 0])


def _chief_and_fans(system: OpticalSystem, obj: ObjectSpec, wavelength_nm: float, eps: float):
    pupil = np.array([[0, 0], [0, eps], [0, -eps], [eps, 0], [-eps, 0]], dtype=float)
    rays, shape = trace_bundle(system, obj, pupil, [wavelength_nm], clip=False)
    return rays, shape


def field_curvature(
    system: OpticalSystem,
    obj: ObjectSpec,
    image_z_mm: float,
    wavelength_nm: float = FRAUNHOFER_NM[PRIMARY],
) -> tuple[NDArray, NDArray]:
    """Tangential and sagittal focus shifts (mm, along z from the image plane) per field, from
    pairs of rays a small pupil fraction either side of the chief ray."""
    rays, shape = _chief_and_fans(system, obj, wavelength_nm, 0.02)
    h = rays.at_z(image_z_mm).reshape(shape[0], 5, 2)
    t = (rays.direction[:, :2] / rays.direction[:, 2:3]).reshape(shape[0], 5, 2)
    tangential = -(h[:, 1, 1] - h[:, 2, 1]) / (t[:, 1, 1] - t[:, 2, 1])
    sagittal = -(h[:, 3, 0] - h[:, 4, 0]) / (t[:, 3, 0] - t[:, 4, 0])
    return tangential, sagittal


def chief_ray_heights(
    system: OpticalSystem, obj: ObjectSpec, image_z_mm: float, wavelength_nm: float = 587.6
) -> NDArray[np.float64]:
    """Image height (y, mm) of each field's chief ray (aimed at the stop centre)."""
    rays, shape = trace_bundle(system, obj, np.zeros((1, 2)), [wavelength_nm], clip=False)
    return rays.at_z(image_z_mm)[:, 1]


def distortion_pct(
    system: OpticalSystem, obj: ObjectSpec, image_z_mm: float, wavelength_nm: float = 587.6
) -> NDArray[np.float64]:
    """100 (y_real - y_paraxial) / y_paraxial of the chief ray per field (0 on axis); the
    paraxial height is f tan(theta) at infinity, the small-field magnification otherwise."""
    fields = np.asarray(obj.fields, dtype=float)
    real = chief_ray_heights(system, obj, image_z_mm, wavelength_nm)
    small = 1e-3 * max(float(np.max(np.abs(fields))), 1e-3)
    probe = chief_ray_heights(system, ObjectSpec((small,), obj.z_mm), image_z_mm, wavelength_nm)
    if obj.at_infinity:
        ideal = probe[0] / np.tan(np.radians(small)) * np.tan(np.radians(fields))
    else:
        ideal = probe[0] / small * fields
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(fields == 0, 0.0, 100 * (real - ideal) / ideal)
