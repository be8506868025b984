"""Spot diagrams, RMS spot radii, focus, field curvature and distortion (paper section 4.3).

An object is either at infinity (fields are angles in degrees, along y) or at a finite plane
(fields are heights in mm, along y). Rays are aimed at pupil samples on the stop surface.

RMS spot radii and centroids are area integrals over the transmitted pupil (RMS_DEFINITION):
each ray carries the share of the stop's area it samples (tracer.gauss_pupil by default), a
vignetted ray weighs 0, and wavelengths are weighted (equally by default).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from retina_gui.core.design.tracer import (
    APERTURE_SLACK,
    OpticalSystem,
    PupilSampling,
    Rays,
    _shared,
    aim_rays,
    gauss_pupil,
    launch,
    monomials,
    trace,
)
from retina_gui.core.errors import RetinaError

FRAUNHOFER_NM = (486.1, 587.6, 656.3)  # F, d, C lines: the paper's blue, green, red
PRIMARY = 1  # index of the d line in FRAUNHOFER_NM
RMS_DEFINITION = (
    "RMS spot radius = sqrt(integral of |x - c|^2 w dA / integral of w dA) over the transmitted "
    "(unvignetted) area of the stop, c the centroid (the same integral of x); per wavelength "
    "about its own centroid, polychromatic about the common centroid with w the wavelength "
    "weight; integrated by pupil quadrature (Forbes 1988: Gauss-Legendre in rho^2, uniform in "
    "azimuth), vignetted rays weigh 0 and the vignetted fraction is the lost share of the area"
)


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
    """make(q, rows) for aim_rays: q is a launch-plane position (infinity) or a pair of
    tangents, of the rays `rows` of `field` (None: all)."""
    if obj.at_infinity:
        theta = np.radians(field)
        direction = np.column_stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)])
        z0 = system.surfaces[0].z_mm - 1.0

        def make(q: NDArray, rows: NDArray | None = None):
            chosen = direction if rows is None else direction[rows]
            return np.column_stack([q, np.full(len(q), z0)]), chosen

        return make
    z_obj = float(obj.z_mm)
    origin = np.column_stack([np.zeros_like(field), field, np.full(len(field), z_obj)])

    def make(q: NDArray, rows: NDArray | None = None):
        return origin if rows is None else origin[rows], np.column_stack([q, np.ones(len(q))])

    return make


def _paraxial_aim(
    system: OpticalSystem, obj: ObjectSpec, targets: NDArray, wavelengths_nm: Sequence[float]
) -> NDArray[np.float64]:
    """Launch parameters of rays reaching `targets` (fields, wavelengths, samples, 2) on the stop
    by the paraxial matrix to it; where it cannot tell (the stop conjugate to the object, or to
    infinity), straight lines to the stop."""
    a, b = np.moveaxis(system.paraxial_matrix(wavelengths_nm, 0, system.stop)[:, 0], -1, 0)
    fields = np.asarray(obj.fields, dtype=float)[:, None, None]
    a, b = a[:, None], b[:, None]
    if obj.at_infinity:  # launched 1 mm before the first vertex: y = q + u there, u = tan(field)
        slope = np.tan(np.radians(fields))
        gain, offset, straight = a, (a + b) * slope, targets
    else:  # from (0, field) at the object: y = field + distance u at the first vertex
        distance = system.surfaces[0].z_mm - obj.z_mm
        gain, offset = a * distance + b, a * fields
        straight = (targets - np.stack([0.0 * fields, fields], axis=-1)) / (
            system.surfaces[system.stop].z_mm - obj.z_mm
        )
    offset = np.stack([0.0 * offset, offset], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        found = (targets - offset) / gain[..., None]
    return np.where(np.isfinite(found) & (np.abs(gain[..., None]) > 1e-12), found, straight)


AIM_HELPERS = np.array([[1e-3, 0.0], [0.0, 1e-3]])  # beside a lone pupil point, to aim it


def _mirror_half(points: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """For pupil points (samples, 2): the samples to trace and, per sample, which traced one it
    is or mirrors (as index + 1, negative for a mirror in x). The system is symmetric about the
    y-z plane (fields lie along y), so a ray through (-x, y) is the mirror image of the ray
    through (x, y): where every point's mirror is among the points (to 1e-9 of the pupil), only
    those with x >= 0 are traced."""
    return _mirror_of(np.ascontiguousarray(points, dtype=float).tobytes())


@lru_cache(maxsize=64)
def _mirror_of(data: bytes) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """_mirror_half of the points whose bytes are `data` (patterns recur: cached)."""
    points = np.frombuffer(data).reshape(-1, 2)
    every = np.arange(len(points))
    keys = np.round(points * 1e9).astype(np.int64)
    by_x = np.lexsort((keys[:, 0], keys[:, 1]))
    by_minus_x = np.lexsort((-keys[:, 0], keys[:, 1]))
    if not np.array_equal(keys[by_x] * [-1, 1], keys[by_minus_x]):
        return _shared(every, every + 1)
    mirror = np.empty_like(every)
    mirror[by_x] = by_minus_x
    traced = np.flatnonzero(keys[:, 0] >= 0)
    slot = np.zeros_like(every)
    slot[traced] = np.arange(1, len(traced) + 1)
    return _shared(traced, np.where(keys[:, 0] >= 0, slot, -slot[mirror]))


def _mirrored(rays: Rays, rows: NDArray[np.intp], sign: NDArray[np.float64]) -> Rays:
    """Rays `rows` of the traced ones, mirrored in x where `sign` is -1."""
    position, direction = rays.position[rows], rays.direction[rows]
    position[:, 0] *= sign
    direction[:, 0] *= sign
    return Rays(position, direction, rays.wavelength[rows], rays.valid[rows])


@dataclass(frozen=True)
class _Aimed:
    """Rays aimed at the stop (_aim): the traced ones as they leave it (unclipped) and each
    surface's hits up to it, the (fields, wavelengths, samples) shape of every sample, and for
    each sample its traced ray's index (None: one each) and -1 where it is that ray's mirror."""

    at_stop: Rays
    hits: list
    shape: tuple[int, int, int]
    launched: Callable[[], Rays]  # the traced rays' launch state
    rows: NDArray[np.intp] | None = None
    sign: NDArray[np.float64] | None = None

    def every(self, rays: Rays) -> Rays:
        """Traced `rays` (in the traced order) as the rays of every sample."""
        return rays if self.rows is None else _mirrored(rays, self.rows, self.sign)

    def every_hit(self, hits: list) -> list:
        """Traced rays' `hits` as every sample's."""
        if self.rows is None:
            return hits
        return [(x[self.rows] * self.sign, y[self.rows]) for x, y in hits]


def _aim(
    system: OpticalSystem, obj: ObjectSpec, pupil: NDArray, wavelengths_nm: Sequence[float]
) -> _Aimed:
    """The rays of every (field, wavelength, pupil sample) aimed (see aimed_rays). A field and
    wavelength's samples are aimed together (aim_rays' groups): a pupil pattern symmetric in x
    is traced on its x >= 0 half and mirrored (_mirror_half), and fewer than three samples get
    helper points beside them, traced while aiming and dropped after."""
    n_f, n_w, n_p = len(obj.fields), len(wavelengths_nm), pupil.shape[-2]
    if n_f == 0 or n_w == 0:
        raise RetinaError("a spot diagram needs at least one field and one wavelength")
    stop_radius = system.surfaces[system.stop].semi_diameter_mm
    if not np.isfinite(stop_radius):
        raise RetinaError(
            "the aperture stop needs a finite semi-diameter (set the EPD or f-number)"
        )
    if pupil.ndim == 2:
        traced, source = _mirror_half(pupil)
        points = np.broadcast_to(pupil[traced], (n_f, n_w, len(traced), 2))
    else:
        source = np.arange(1, n_p + 1)
        points = pupil
    helpers = max(3 - points.shape[2], 0)
    if helpers:
        points = np.concatenate([points, points[..., :1, :] + AIM_HELPERS[:helpers]], axis=2)
    members = points.shape[2]
    field = np.repeat(np.asarray(obj.fields, dtype=float), n_w * members)
    wavelength = np.tile(np.repeat(np.arange(n_w), members), n_f)
    targets = points * stop_radius
    guess = _paraxial_aim(system, obj, targets, wavelengths_nm).reshape(-1, 2)
    make = _launcher(system, obj, field)
    q, at_stop, hits = aim_rays(
        system, make, targets.reshape(-1, 2), wavelength, wavelengths_nm, guess, n_f * n_w
    )
    aimed = _Aimed(at_stop, hits, (n_f, n_w, n_p), lambda: launch(*make(q), wavelength))
    if members == n_p and np.all(source == np.arange(1, n_p + 1)):
        return aimed
    rows = (np.arange(n_f * n_w)[:, None] * members + np.abs(source) - 1).ravel()
    return replace(aimed, rows=rows, sign=np.tile(np.where(source < 0, -1.0, 1.0), n_f * n_w))


def aimed_rays(
    system: OpticalSystem,
    obj: ObjectSpec,
    pupil: NDArray[np.float64],
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
) -> tuple[Rays, tuple[int, int, int]]:
    """Launch state of the rays for every (field, wavelength, pupil sample), aimed at `pupil`
    (unit-pupil coordinates times the stop's semi-diameter: (samples, 2), or (fields,
    wavelengths, samples, 2) for samples of their own), and the (fields, wavelengths, samples)
    shape they flatten."""
    aimed = _aim(system, obj, pupil, wavelengths_nm)
    return aimed.every(aimed.launched()), aimed.shape


def _bundle(
    system: OpticalSystem, obj: ObjectSpec, pupil: NDArray, wavelengths_nm: Sequence[float]
) -> tuple[Rays, NDArray[np.float64], Callable[[], list], tuple[int, int, int]]:
    """The aimed rays traced unclipped through the whole system (the aiming's last pass carried
    on past the stop), each one's squared distance from the axis at every surface (surfaces,
    rays), every surface's hits (trace's `hits`, when asked for) and their shape."""
    aimed = _aim(system, obj, pupil, wavelengths_nm)
    found = list(aimed.hits)
    rays = trace(
        system, aimed.at_stop, wavelengths_nm, clip=False, hits=found, first=system.stop + 1
    )
    radius2 = np.array([x * x + y * y for x, y in found])  # a mirror's as its ray's
    if aimed.rows is not None:
        radius2 = radius2[:, aimed.rows]
    return aimed.every(rays), radius2, lambda: aimed.every_hit(found), aimed.shape


def trace_bundle(
    system: OpticalSystem,
    obj: ObjectSpec,
    pupil: NDArray[np.float64],
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
    clip: bool = True,
    hits: list | None = None,
) -> tuple[Rays, tuple[int, int, int]]:
    """The aimed rays (see aimed_rays) traced through the whole system, and their shape: the
    aiming's last pass carried on past the stop; `hits` as trace's."""
    rays, radius2, found, shape = _bundle(system, obj, pupil, wavelengths_nm)
    if clip:
        rays.valid &= _transmitted(radius2, _limits(system)[0])
    if hits is not None:
        hits += found()
    return rays, shape


MARGIN_DEGREE = 4  # polynomial in the pupil coordinates fitted to each aperture's margin
REGION_GRID = 32  # points across the pupil where the transmitted region's centre is found
REACH_SAMPLES = 65  # points along an arm from that centre where its edge is bracketed
REACH_STEPS = 3  # regula falsi steps then refining each edge


def transmitted_region(
    points: NDArray[np.float64],
    hits: NDArray[np.float64],
    limits: NDArray[np.float64],
    directions: NDArray[np.float64],
    centre: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The transmitted pupil as seen from inside it: its centre c (fields, wavelengths, 2) and
    its reach r(theta_k) from c along each of `directions` (arms, 2) -> (fields, wavelengths,
    arms), in unit-pupil coordinates. The rays traced unclipped from `points` ((samples, 2) or
    (fields, wavelengths, samples, 2)) cross the clipping surfaces (semi-diameters `limits`) at
    `hits` (fields, wavelengths, samples, surfaces, 2), which are fitted by polynomials in the
    pupil coordinates; c (unless given) is the centroid of the grid points where every surface
    and the stop (|p| <= 1) transmit, and r the first point along each arm where one stops
    transmitting (the region, an intersection of near-circular apertures, is convex: every arm
    from c leaves it once). A field and wavelength transmitting nowhere gets reach 0."""
    n_f, n_w, n_p, n_s, _ = hits.shape
    points = np.broadcast_to(points, (n_f, n_w, n_p, 2))
    mean = points.mean(axis=2, keepdims=True)
    spread = np.maximum(np.abs(points - mean).max(axis=(2, 3), keepdims=True), 1e-12)

    def basis(at: NDArray) -> NDArray:  # monomials of coordinates local to the samples
        local = (at.reshape(n_f, n_w, -1, 2) - mean) / spread
        return monomials(local, MARGIN_DEGREE).reshape(*at.shape[:-1], -1)

    coefficients = np.linalg.pinv(basis(points)) @ hits.reshape(n_f, n_w, n_p, 2 * n_s)

    def least(at: NDArray) -> NDArray:
        """The least margin 1 - (h / R)^2, the stop's 1 - |p|^2 included, at pupil points
        (fields, wavelengths, ..., 2)."""
        fitted = (basis(at).reshape(n_f, n_w, -1, len(coefficients[0, 0])) @ coefficients).reshape(
            *at.shape[:-1], 2 * n_s
        )
        height2 = np.sum(fitted.reshape(*fitted.shape[:-1], n_s, 2) ** 2, axis=-1)
        return np.minimum((1 - height2 / limits**2).min(axis=-1), 1 - np.sum(at**2, axis=-1))

    count = np.ones((n_f, n_w), dtype=int)
    if centre is None:
        line = np.linspace(-1.0, 1.0, REGION_GRID)
        grid = np.stack(np.meshgrid(line, line), axis=-1).reshape(-1, 2)
        grid = grid[np.sum(grid**2, axis=1) <= 1]
        inside = least(np.broadcast_to(grid, (n_f, n_w, *grid.shape))) >= 0
        count = inside.sum(axis=-1)
        centre = np.einsum("fwg,gc->fwc", inside, grid) / np.maximum(count, 1)[..., None]
    reach = np.linspace(0.0, 2.0, REACH_SAMPLES)
    along = centre[:, :, None, None, :] + reach[:, None] * directions[:, None, :]  # (f,w,k,j,2)
    edge = least(along)
    out = np.argmax(edge < 0, axis=-1)  # the stop's margin is < 0 before reach 2
    low, high = reach[np.maximum(out - 1, 0)], reach[out]
    at_low = np.take_along_axis(edge, np.maximum(out - 1, 0)[..., None], -1)[..., 0]
    at_high = np.take_along_axis(edge, out[..., None], -1)[..., 0]

    def secant() -> NDArray:
        return low + (high - low) * at_low / np.where(at_low == at_high, 1.0, at_low - at_high)

    for _ in range(REACH_STEPS):  # regula falsi inside each bracket
        middle = secant()
        at_middle = least(centre[:, :, None, :] + middle[..., None] * directions)
        below = at_middle < 0
        high, at_high = np.where(below, middle, high), np.where(below, at_middle, at_high)
        low, at_low = np.where(below, low, middle), np.where(below, at_low, at_middle)
    return centre, np.where((count > 0)[..., None] & (out > 0), secant(), 0.0)


def _limits(system: OpticalSystem) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The surfaces' semi-diameters and which of them clip beside the stop."""
    limits = np.array([s.semi_diameter_mm for s in system.surfaces])
    return limits, np.isfinite(limits) & (np.arange(len(limits)) != system.stop)


def _transmitted(radius2: NDArray[np.float64], limits: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each ray passed every surface's clear aperture (see _squared_radii)."""
    return np.all(radius2 <= (limits * APERTURE_SLACK)[:, None] ** 2, axis=0)


def _clipping_hits(
    system: OpticalSystem, hits: list, shape: tuple[int, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where the rays cross every clipping surface but the stop (where the pupil coordinate
    bounds them), (fields, wavelengths, samples, surfaces, 2), from trace's `hits`, and those
    surfaces' semi-diameters."""
    limits, clipping = _limits(system)
    chosen = np.flatnonzero(clipping)
    found = np.array([hits[i] for i in chosen]).reshape(len(chosen), 2, len(hits[0][0]))
    return found.transpose(2, 0, 1).reshape(*shape, -1, 2), limits[chosen]


REGION_SLACK = 1.05  # the refitting pass reaches this far past the estimated edge


def trace_pupil(
    system: OpticalSystem,
    obj: ObjectSpec,
    pupil: PupilSampling,
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
) -> tuple[Rays, tuple[int, int, int], NDArray[np.float64]]:
    """The rays of `pupil` traced through the system, their (fields, wavelengths, samples)
    shape and the share of the stop's area each stands for, (fields, wavelengths, samples), 0
    for a vignetted ray. Where the clear apertures cut the pupil of a quadrature, it is laid
    over the transmitted region instead: Gauss nodes in u = (r / reach(theta))^2 along arms
    from the region's centre (transmitted_region), weights scaled by reach^2, so the area
    integral stays Gaussian over the transmitted pupil alone. The region is found from the
    pupil's own rays, then refitted from rays laid just past its estimated edge."""
    rays, radius2, found, shape = _bundle(system, obj, pupil.points, wavelengths_nm)
    weights = np.broadcast_to(pupil.weights, shape)
    limits, clipping = _limits(system)
    rays.valid &= _transmitted(radius2, limits)
    inside = radius2[clipping] <= limits[clipping, None] ** 2
    if not pupil.rings or np.all(inside) or not np.all(np.isfinite(radius2[clipping])):
        return rays, shape, np.where(rays.valid.reshape(shape), weights, 0.0)  # lost rays weigh 0
    hits, limits = _clipping_hits(system, found(), shape)
    directions = pupil.points[: pupil.arms] / np.hypot(*pupil.points[: pupil.arms].T)[:, None]
    radius = np.hypot(*pupil.points[:: pupil.arms].T)  # Gauss nodes sqrt(u_i) on each arm

    def laid(centre: NDArray, reach: NDArray) -> NDArray:
        offsets = reach[:, :, None, :, None] * radius[:, None, None] * directions  # (f,w,i,k,2)
        return (centre[:, :, None, None, :] + offsets).reshape(*shape, 2)

    centre, reach = transmitted_region(pupil.points, hits, limits, directions)
    points = laid(centre, REGION_SLACK * reach)
    found = []
    trace_bundle(system, obj, points, wavelengths_nm, clip=False, hits=found)
    hits, _ = _clipping_hits(system, found, shape)
    if np.all(np.isfinite(hits)):
        _, reach = transmitted_region(points, hits, limits, directions, centre)
    traced, _ = trace_bundle(system, obj, laid(centre, reach), wavelengths_nm)
    scaled = weights.reshape(*shape[:2], pupil.rings, pupil.arms) * reach[:, :, None, :] ** 2
    return traced, shape, np.where(traced.valid.reshape(shape), scaled.reshape(shape), 0.0)


def wavelength_weights(
    weights: Sequence[float] | None, wavelengths_nm: Sequence[float]
) -> NDArray[np.float64]:
    """The wavelength weights normalised to sum 1 (equal when `weights` is None)."""
    found = np.ones(len(wavelengths_nm)) if weights is None else np.asarray(weights, dtype=float)
    if found.shape != (len(wavelengths_nm),) or not np.all(np.isfinite(found) & (found >= 0)):
        raise RetinaError(
            f"give one finite weight >= 0 per wavelength ({len(wavelengths_nm)}), got {weights}"
        )
    if not found.sum() > 0:
        raise RetinaError("at least one wavelength weight must be > 0")
    return found / found.sum()


@dataclass(frozen=True)
class SpotDiagram:
    """Ray hits on an image plane: xy_mm (fields, wavelengths, samples, 2), validity, the share
    of the stop's area each ray stands for (fields, wavelengths, samples; 0 where vignetted)
    and the wavelength weights (wavelengths,), summing to 1."""

    fields: tuple[float, ...]
    wavelengths_nm: tuple[float, ...]
    xy_mm: NDArray[np.float64]
    valid: NDArray[np.bool_]
    image_z_mm: float
    pupil_weights: NDArray[np.float64]
    wavelength_weights: NDArray[np.float64]
    pupil_label: str

    def _weights(self) -> NDArray[np.float64]:
        """w[field, wavelength, sample]: wavelength weight x pupil area, 0 where vignetted."""
        return self.pupil_weights * self.wavelength_weights[:, None]

    def _stats(self, axes: tuple[int, ...]) -> tuple[NDArray, NDArray]:
        """RMS radius and centroid over `axes`; across wavelengths (axis 1) they are weighted."""
        w = self._weights() if 1 in axes else self.pupil_weights
        total = w.sum(axis=axes, keepdims=True)
        xy = np.where(self.valid[..., None], self.xy_mm, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):  # a field lost whole is NaN
            centroid = (w[..., None] * xy).sum(axis=axes, keepdims=True) / total[..., None]
            r2 = np.sum((xy - centroid) ** 2, axis=-1)
            return np.sqrt((w * r2).sum(axis=axes, keepdims=True) / total), centroid

    def rms_um(self) -> NDArray[np.float64]:
        """RMS radius about each wavelength's centroid, (fields, wavelengths), um."""
        return 1000 * self._stats((2,))[0][..., 0]

    def polychromatic_rms_um(self) -> NDArray[np.float64]:
        """RMS radius of all wavelengths together about their common centroid, per field (um)."""
        return 1000 * self._stats((1, 2))[0][:, 0, 0]

    def centroid_mm(self) -> NDArray[np.float64]:
        """Polychromatic centroid per field, (fields, 2)."""
        return self._stats((1, 2))[1][:, 0, 0, :]

    def vignetted_fraction(self) -> NDArray[np.float64]:
        """Share of the pupil's area (wavelength-weighted) whose rays are lost, per field (0 below
        the weights' rounding error)."""
        lost = 1 - self._weights().sum(axis=(1, 2))
        return np.where(lost < 1e-12, 0.0, lost)

    def rms_definition(self) -> str:
        """What the RMS figures are, with this diagram's pupil sampling and wavelength weights."""
        return rms_definition(self.pupil_label, self.wavelengths_nm, self.wavelength_weights)


def rms_definition(
    pupil_label: str, wavelengths_nm: Sequence[float], weights: Sequence[float]
) -> str:
    """RMS_DEFINITION with the pupil sampling and the (normalised) wavelength weights used."""
    spectrum = ", ".join(
        f"{nm:g} nm {w:.3g}" for nm, w in zip(wavelengths_nm, weights, strict=True)
    )
    return f"{RMS_DEFINITION}; pupil: {pupil_label}; wavelength weights: {spectrum}"


def spot_diagram(
    system: OpticalSystem,
    obj: ObjectSpec,
    image_z_mm: float | None = None,
    wavelengths_nm: Sequence[float] = FRAUNHOFER_NM,
    pupil: PupilSampling | None = None,
    focus: str = "given",
    weights: Sequence[float] | None = None,
) -> SpotDiagram:
    """Spot diagram on the plane `image_z_mm` or, with `focus` "best", on the plane minimising
    the summed polychromatic RMS spot; `pupil` samples the stop (default gauss_pupil()) and
    `weights` weigh the wavelengths (default equal)."""
    pupil = gauss_pupil() if pupil is None else pupil
    spectrum = wavelength_weights(weights, wavelengths_nm)
    rays, shape, area = trace_pupil(system, obj, pupil, wavelengths_nm)
    if focus == "best":
        image_z_mm = best_focus_z(rays, shape, area * spectrum[:, None])
    elif image_z_mm is None:
        raise RetinaError("give the image plane position or use focus='best'")
    xy = rays.at_z(image_z_mm).reshape(*shape, 2)
    valid = rays.valid.reshape(shape)
    if not valid.any(axis=(1, 2)).all():
        raise RetinaError(
            "every ray of a field is vignetted: reduce the field or the aperture, or check the "
            "lens clear apertures and spacings"
        )
    return SpotDiagram(
        tuple(obj.fields),
        tuple(wavelengths_nm),
        xy,
        valid,
        float(image_z_mm),
        area,
        spectrum,
        pupil.label,
    )


def best_focus_z(
    rays: Rays, shape: tuple[int, int, int], weights: NDArray[np.float64] | None = None
) -> float:
    """The plane z minimising the sum over fields of the polychromatic RMS radius squared, each
    ray weighted by `weights` (broadcast to `shape`; default equal) when it is not vignetted:
    each ray's height is h0 + dz t (t its slope), so the summed variance is quadratic in dz."""
    z0 = float(np.nanmedian(rays.position[:, 2]))
    ok = rays.valid[:, None]
    h0 = np.where(ok, rays.at_z(z0), 0.0).reshape(shape[0], -1, 2)
    slope = np.where(ok, rays.direction[:, :2] / rays.direction[:, 2:3], 0.0)
    slope = slope.reshape(shape[0], -1, 2)
    weights = 1.0 if weights is None else weights
    w = (rays.valid.reshape(shape) * weights).reshape(shape[0], -1, 1)
    total = np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    h0c = h0 - (h0 * w).sum(axis=1, keepdims=True) / total
    tc = slope - (slope * w).sum(axis=1, keepdims=True) / total
    num = np.nansum(w * h0c * tc / total)
    den = np.nansum(w * tc * tc / total)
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
