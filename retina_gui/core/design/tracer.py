"""A vectorised sequential ray tracer: spherical surfaces and ideal (paraxial) lenses along z.

Every ray carries its wavelength, so a whole spot diagram (fields x wavelengths x pupil samples)
is one pass of numpy arithmetic per surface. Positions in mm, directions as unit vectors, z along
the light. Rays that miss a surface, totally reflect or leave a clear aperture are flagged invalid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.design.glass import refractive_index
from retina_gui.core.design.prescription import Lens
from retina_gui.core.errors import RetinaError


@dataclass(frozen=True)
class Surface:
    """A surface at axial position `z_mm`: a sphere of `curvature` (1/mm, 0 flat) or, with
    `focal_mm` set, an ideal lens; `material` fills the space after it ("" is air). Rays pass
    inside `semi_diameter_mm` (the clear aperture); the glass reaches to
    `mechanical_semi_diameter_mm` (None: the same), where neighbouring lenses may touch."""

    z_mm: float
    curvature: float = 0.0
    semi_diameter_mm: float = math.inf
    material: str = ""
    focal_mm: float | None = None
    glass_vendors: tuple[str, ...] = ()
    label: str = ""
    mechanical_semi_diameter_mm: float | None = None

    @property
    def rim_mm(self) -> float:
        """The semi-diameter of the glass (mechanical, else clear)."""
        if self.mechanical_semi_diameter_mm is None:
            return self.semi_diameter_mm
        return self.mechanical_semi_diameter_mm


@dataclass(frozen=True)
class OpticalSystem:
    """Surfaces in the order the light meets them; `stop` indexes the aperture-stop surface."""

    surfaces: tuple[Surface, ...]
    stop: int = 0
    _index_cache: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        z = [s.z_mm for s in self.surfaces]
        if not self.surfaces or not 0 <= self.stop < len(self.surfaces):
            raise RetinaError("an optical system needs surfaces and a stop among them")
        if any(b < a for a, b in zip(z, z[1:], strict=False)):
            raise RetinaError(f"surfaces must be in increasing z order, got z = {z}")

    def indices(self, wavelengths_nm: Sequence[float]) -> NDArray[np.float64]:
        """Refractive index after each surface (rows) at each wavelength (columns); row 0 of the
        returned array is the object space (air), row i + 1 the space after surface i."""
        key = tuple(float(w) for w in wavelengths_nm)
        if key not in self._index_cache:
            rows = [np.ones(len(key))]
            rows += [refractive_index(s.material, key, s.glass_vendors) for s in self.surfaces]
            self._index_cache[key] = np.array(rows)
        return self._index_cache[key]

    def refraction(
        self, wavelengths_nm: Sequence[float], first: int = 0, stop: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """For surfaces `first` to `stop` (exclusive, default all) at each wavelength: mu = n
        before / n after, mu^2 and 1 - mu^2 stacked (3, surfaces, wavelengths), and which
        surfaces change the index (cached: a trace and every aiming pass need them)."""
        stop = len(self.surfaces) if stop is None else stop
        key = ("refraction", tuple(float(w) for w in wavelengths_nm), first, stop)
        if key not in self._index_cache:
            n = self.indices(wavelengths_nm)[first : stop + 1]
            mu = n[:-1] / n[1:]
            tables = np.stack([mu, mu * mu, 1 - mu * mu])
            self._index_cache[key] = _shared(tables, (n[:-1] != n[1:]).any(axis=1))
        return self._index_cache[key]

    def paraxial_matrix(
        self, wavelength_nm: float | Sequence[float], first: int = 0, last: int | None = None
    ) -> NDArray[np.float64]:
        """ABCD matrix (y, n u) from surface `first` to surface `last` (inclusive): (2, 2) for
        one wavelength, (wavelengths, 2, 2) for a sequence of them. Its columns are the
        paraxial rays (1, 0) and (0, 1) traced through: n u -= power y at a surface, y += n u
        distance / n after it (cached: every spot diagram starts its aiming from it)."""
        last = len(self.surfaces) - 1 if last is None else last
        wavelengths = np.atleast_1d(wavelength_nm)
        key = ("paraxial", tuple(wavelengths.tolist()), first, last)
        if key not in self._index_cache:
            self._index_cache[key] = self._paraxial_matrix(wavelengths, first, last)
        found = self._index_cache[key]
        return found.copy() if not np.isscalar(wavelength_nm) else found[0].copy()

    def _paraxial_matrix(
        self, wavelengths_nm: NDArray[np.float64], first: int, last: int
    ) -> NDArray[np.float64]:
        """paraxial_matrix, computed: (wavelengths, 2, 2)."""
        n = self.indices(wavelengths_nm)[first : last + 2]  # (surfaces + 1, w)
        chosen = self.surfaces[first : last + 1]
        curvature = np.array([[s.curvature] for s in chosen])
        power = (n[1:] - n[:-1]) * curvature
        for i, s in enumerate(chosen):
            if s.focal_mm is not None:
                power[i] = 1 / s.focal_mm
        reduced = np.diff([s.z_mm for s in chosen])[:, None] / n[1:-1]
        m = np.zeros((2, 2, n.shape[1]))
        m[0, 0] = m[1, 1] = 1.0
        for i in range(len(chosen)):
            if i:
                m[0] += reduced[i - 1] * m[1]
            m[1] -= power[i] * m[0]
        return _shared(np.moveaxis(m, -1, 0))[0]


def lens_surfaces(lens: Lens, z_mm: float, label: str = "") -> list[Surface]:
    """The surfaces of a catalogue lens whose first vertex sits at `z_mm`, transmitting inside
    its clear aperture."""
    surfaces, z = [], z_mm
    for s, clear in zip(lens.surfaces, lens.clear_semi_diameters_mm(), strict=True):
        curvature = 0.0 if math.isinf(s.radius_mm) else 1 / s.radius_mm
        surfaces.append(
            Surface(
                z,
                curvature,
                clear,
                s.material,
                None,
                lens.glass_vendors,
                label or lens.part,
                s.semi_diameter_mm,
            )
        )
        z += s.thickness_mm
    return surfaces


def stack(lenses: Sequence[Lens], gaps_mm: Sequence[float], z_mm: float = 0.0) -> list[Surface]:
    """Lenses in a row, `gaps_mm` the air gaps from one lens's last vertex to the next's first."""
    if len(gaps_mm) != len(lenses) - 1:
        raise RetinaError(
            f"{len(lenses)} lenses need {len(lenses) - 1} air gaps, got {len(gaps_mm)}"
        )
    surfaces, z = [], z_mm
    for number, lens in enumerate(lenses):
        surfaces += lens_surfaces(lens, z)
        z += lens.length_mm + (gaps_mm[number] if number < len(gaps_mm) else 0.0)
    return surfaces


@dataclass
class Rays:
    """A bundle of rays: positions (N, 3), unit directions (N, 3), wavelength column per ray."""

    position: NDArray[np.float64]
    direction: NDArray[np.float64]
    wavelength: NDArray[np.intp]
    valid: NDArray[np.bool_]

    def at_z(self, z_mm: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) transverse positions where the rays cross the plane(s) z = `z_mm`."""
        t = (np.asarray(z_mm, dtype=float) - self.position[:, 2]) / self.direction[:, 2]
        return self.position[:, :2] + t[:, None] * self.direction[:, :2]


def launch(origin: ArrayLike, direction: ArrayLike, wavelength: ArrayLike) -> Rays:
    origin = np.asarray(origin, dtype=float)
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.sqrt(np.einsum("...i,...i->...", direction, direction))[..., None]
    wavelength = np.asarray(wavelength, dtype=np.intp)
    return Rays(origin.copy(), direction, wavelength, np.ones(len(origin), dtype=bool))


def trace(
    system: OpticalSystem,
    rays: Rays,
    wavelengths_nm: Sequence[float],
    last: int | None = None,
    clip: bool = True,
    hits: list | None = None,
    first: int = 0,
) -> Rays:
    """Trace `rays` through surfaces `first` (rays that already left the surfaces before it) to
    `last` (inclusive, default all), every ray at once, one numpy pass per surface; `hits`, if
    given, receives each surface's transverse ray positions (x, y), in surface order. A ray that
    misses a surface or totally reflects is left non-finite, hence invalid."""
    stop = len(system.surfaces) if last is None else last + 1
    per_ray = system.refraction(wavelengths_nm, first, stop)[0].take(rays.wavelength, axis=2)
    return _trace(system, rays, wavelengths_nm, per_ray, first, stop, clip, hits)


def _trace(
    system: OpticalSystem,
    rays: Rays,
    wavelengths_nm: Sequence[float],
    per_ray: NDArray[np.float64],
    first: int,
    stop: int,
    clip: bool,
    hits: list | None,
) -> Rays:
    """trace through surfaces `first` to `stop` (exclusive), given each ray's refraction
    tables `per_ray` (3, surfaces, rays: OpticalSystem.refraction's at its wavelength)."""
    mu, mu2, keep = per_ray
    bends = system.refraction(wavelengths_nm, first, stop)[1]
    x, y, dz = rays.position.T
    kx, ky, kz = np.array(rays.direction.T, order="C")  # updated in place below
    valid, vertex = rays.valid.copy(), 0.0  # z = vertex + dz
    with np.errstate(invalid="ignore", divide="ignore"):
        for i, s in enumerate(system.surfaces[first:stop]):
            # to the vertex plane, then to the sphere c (x^2 + y^2 + z^2) - 2 z = 0 (z from the
            # vertex) along the ray, the root nearest the vertex; the root of the discriminant
            # is the cosine of incidence (Welford, Aberrations of Optical Systems, 4.4); arrays
            # are updated in place, x and y made anew at each surface (`hits` keeps them)
            t = s.z_mm - vertex - dz
            t /= kz
            x, y, vertex = t * kx + x, t * ky + y, s.z_mm
            c = s.curvature if s.focal_mm is None else 0.0
            if c != 0:
                f = x * x
                f += y * y
                f *= c
                g = x * kx
                g += y * ky
                g *= -c
                g += kz
                disc = g * g
                disc -= c * f
                cos_i = np.sqrt(disc)
                t = g + cos_i
                np.divide(f, t, out=t)
                x += t * kx
                y += t * ky
                dz = t * kz
            else:
                disc, cos_i, dz = kz * kz, kz, 0.0
            if hits is not None:
                hits.append((x, y))
            if clip and math.isfinite(s.semi_diameter_mm):
                valid &= _inside(s, x, y)
            if s.focal_mm is not None:  # ideal lens: tangents change by -height/f
                kx /= kz
                kx -= x / s.focal_mm
                ky /= kz
                ky -= y / s.focal_mm
                kz = kx * kx
                kz += ky * ky
                kz += 1.0
                np.sqrt(kz, out=kz)
                np.divide(1.0, kz, out=kz)
                kx *= kz
                ky *= kz
            elif c != 0 or bends[i]:  # Snell: k' = mu k + gamma m, m = (-c x, -c y, 1 - c dz)
                m = mu[i]
                gamma = mu2[i] * disc
                gamma += keep[i]
                np.sqrt(gamma, out=gamma)
                gamma -= m * cos_i
                kx *= m
                ky *= m
                kz *= m
                kz += gamma
                if c != 0:
                    gamma *= c
                    kx -= gamma * x
                    ky -= gamma * y
                    kz -= gamma * dz
    z = vertex + dz if np.ndim(dz) else np.full_like(x, vertex + dz)
    valid &= np.isfinite(x + y + z + kx + ky + kz)  # a sum of finite terms is finite
    return Rays(np.column_stack([x, y, z]), np.column_stack([kx, ky, kz]), rays.wavelength, valid)


APERTURE_SLACK = 1 + 1e-9  # a ray this close to an aperture's edge (relative) passes it


def _inside(surface: Surface, x: NDArray, y: NDArray) -> NDArray[np.bool_]:
    return x * x + y * y <= (surface.semi_diameter_mm * APERTURE_SLACK) ** 2


@dataclass(frozen=True)
class PupilSampling:
    """Points on the unit pupil (N, 2) and the share of the pupil's area each stands for (N,),
    summing to 1, so that a weighted sum over the points is the pupil's area mean. A quadrature
    (`rings` > 0) orders its points ring-major: point i arms + k is node i on arm k."""

    points: NDArray[np.float64]
    weights: NDArray[np.float64]
    label: str
    rings: int = 0
    arms: int = 0


# The default pupil quadrature, 4 rings x 32 arms = 128 rays per field and wavelength: within
# 0.1 % of the converged RMS for the bundled designs, vignetted or not (the arms are for the
# corners of a vignetted pupil; 4 rings are exact up to rho^14).
GAUSS_RINGS, GAUSS_ARMS = 4, 32


@lru_cache(maxsize=32)
def gauss_pupil(rings: int = GAUSS_RINGS, arms: int = GAUSS_ARMS) -> PupilSampling:
    """Forbes' pupil quadrature (JOSA A 5, 1988): Gauss-Legendre nodes u_i, weights w_i on
    [0, 1] in u = rho^2 (the area coordinate, so rho d rho d theta = du d theta / 2) times
    `arms` equally spaced azimuths theta_k = (k + 1/2) 2 pi / arms. It is exact for integrands
    polynomial in rho^2 of degree < 2 rings and trigonometric in theta of order < arms; the
    azimuths are symmetric about both pupil axes for an even number of arms."""
    if rings < 1 or arms < 1:
        raise RetinaError(f"pupil quadrature needs rings and arms >= 1, got {rings} x {arms}")
    nodes, weights = np.polynomial.legendre.leggauss(rings)
    rho = np.sqrt((nodes + 1) / 2)
    theta = 2 * np.pi * (np.arange(arms) + 0.5) / arms
    points = np.column_stack(
        [np.outer(rho, np.cos(theta)).ravel(), np.outer(rho, np.sin(theta)).ravel()]
    )
    label = f"Gauss-Legendre in rho^2, {rings} rings x {arms} arms"
    weights = np.repeat(weights / 2 / arms, arms)
    for shared in (points, weights):  # one sampling serves every caller (cached)
        shared.flags.writeable = False
    return PupilSampling(points, weights, label, rings, arms)


def hexapolar(rings: int) -> PupilSampling:
    """1 + 3 rings (rings + 1) unit-pupil samples, the centre and rings of 6 i points, each
    weighted by the area of its annulus (rings i +- 1/2, clipped to the pupil) over its count:
    for drawing spot diagrams (its RMS converges as 1 / rings^2)."""
    if rings < 1:
        raise RetinaError(f"pupil sampling needs at least one ring, got {rings}")
    counts = 6 * np.arange(1, rings + 1)
    ring = np.repeat(np.arange(1, rings + 1), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    theta = 2 * np.pi * (np.arange(len(ring)) - start) / np.repeat(counts, counts)
    radius = ring / rings
    points = np.vstack(
        [[0.0, 0.0], np.column_stack([radius * np.cos(theta), radius * np.sin(theta)])]
    )
    outer = np.minimum(np.r_[0, ring] + 0.5, rings)
    inner = np.maximum(np.r_[0, ring] - 0.5, 0)
    weights = (outer**2 - inner**2) / rings**2 / np.r_[1, np.repeat(counts, counts)]
    return PupilSampling(points, weights, f"hexapolar, {rings} rings")


def square_grid(across: int) -> PupilSampling:
    """The points of an `across` x `across` square grid inside the unit pupil, equally weighted
    (each stands for one grid cell): for drawing spot diagrams."""
    if across < 2:
        raise RetinaError(f"a square pupil grid needs at least 2 points across, got {across}")
    line = np.linspace(-1.0, 1.0, across)
    x, y = (v.ravel() for v in np.meshgrid(line, line))
    inside = x**2 + y**2 <= 1 + 1e-12
    points = np.column_stack([x[inside], y[inside]])
    return PupilSampling(points, np.full(len(points), 1 / len(points)), f"square, {across} across")


def monomials(points: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    """x^a y^b for a + b <= `degree` of points (..., 2), as (..., terms)."""
    terms = _terms(points.reshape(1, -1, 2), degree)[0]
    return terms.T.reshape(*points.shape[:-1], len(terms))


def _terms(points: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    """monomials of points (groups, members, 2) laid out (groups, terms, members)."""
    powers = np.empty((degree + 1, 2, *points.shape[:2]))  # x^j and y^j
    powers[0] = 1.0
    if degree:
        powers[1] = np.moveaxis(points, -1, 0)
    for j in range(2, degree + 1):
        np.multiply(powers[j - 1], powers[1], out=powers[j])
    a, b = _exponents(degree)
    return np.ascontiguousarray(np.swapaxes(powers[a, 0] * powers[b, 1], 0, 1))


@lru_cache(maxsize=8)
def _exponents(degree: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The exponents (a, b) of monomials' terms, in their order."""
    pairs = [(a, b) for a in range(degree + 1) for b in range(degree + 1 - a)]
    return _shared(np.array([a for a, _ in pairs]), np.array([b for _, b in pairs]))


def _shared(*arrays: NDArray) -> tuple[NDArray, ...]:
    """`arrays` made read-only, to be handed out from a cache."""
    for array in arrays:
        array.flags.writeable = False
    return arrays


AIM_DEGREE = 5  # degree of the polynomial map (stop point -> launch parameters) aiming fits


def _aim_step(
    hit: NDArray, q: NDArray, target: NDArray, centre: NDArray, spread: NDArray, degree: int
) -> NDArray:
    """Launch parameters moved by one aiming step, arrays (groups, members, 2): q + P(target) -
    P(hit), P the least-squares polynomial q = P(hit) over each group's finite rays (in
    coordinates (hit - centre) / spread, `target` already in them); a ray lost on the way gets
    P(target), a group lost whole keeps q."""
    ok = np.isfinite(hit).all(axis=-1, keepdims=True)
    whole = bool(ok.all())
    local = (hit - centre) / spread if whole else np.where(ok, (hit - centre) / spread, 0.0)
    terms = _terms(local, degree)  # (groups, terms, members)
    if not whole:
        terms *= np.swapaxes(ok, 1, 2)
    gram = terms @ np.swapaxes(terms, 1, 2)
    diagonal = gram.reshape(len(gram), -1)[:, :: gram.shape[-1] + 1]  # a view into gram
    diagonal += 1e-13 * diagonal.sum(axis=1, keepdims=True) + 1e-300  # a ridge
    coefficients = np.linalg.solve(gram, terms @ (q if whole else np.where(ok, q, 0.0)))
    moved = q + (target - np.swapaxes(terms, 1, 2)) @ coefficients
    if whole:
        return moved
    moved = np.where(ok, moved, target @ coefficients)
    return np.where(ok.any(axis=1, keepdims=True), moved, q)


AIM_STEP = 1e-6  # finite-difference step of launch parameters for rays the fit does not serve


def _newton_step(at: NDArray, beside: NDArray, target: NDArray, q: NDArray) -> NDArray:
    """q moved by a Newton step with the finite-difference Jacobian of the stop points `at` of
    rays launched at q and `beside` (2, rays, 2) of rays launched AIM_STEP along each parameter;
    a ray whose Jacobian is lost keeps q."""
    jx, jy = (beside - at) / AIM_STEP
    f = at - target
    with np.errstate(invalid="ignore", divide="ignore"):
        det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
        dq0 = -(jy[:, 1] * f[:, 0] - jy[:, 0] * f[:, 1]) / det
        dq1 = -(-jx[:, 1] * f[:, 0] + jx[:, 0] * f[:, 1]) / det
    return q + np.nan_to_num(np.column_stack([dq0, dq1]), nan=0.0, posinf=0.0, neginf=0.0)


def aim_rays(
    system: OpticalSystem,
    make: Callable[[NDArray, NDArray | None], tuple[NDArray, NDArray]],
    targets: NDArray[np.float64],
    wavelength: NDArray[np.intp],
    wavelengths_nm: Sequence[float],
    guess: NDArray[np.float64] | None = None,
    groups: int = 1,
    iterations: int = 12,
    tolerance_mm: float = 1e-9,
) -> tuple[NDArray[np.float64], Rays, list]:
    """Ray aiming: launch parameters q (N, 2) with `make(q, rows)` -> (origins, directions) of
    rays `rows` (None: all) whose rays cross the stop surface at `targets` (N, 2) within
    `tolerance_mm` (clear apertures ignored while aiming, as optical design codes do). The rays
    come in `groups` equal runs, each (a field at one wavelength) a smooth map from q to the
    stop. A pass traces every ray once and moves it by a Newton step whose derivatives are
    those of a polynomial fitted to its group's (stop point, q) pairs of that pass, q +=
    P(target) - P(stop point): no rays are traced for derivatives, and the fit's own error
    shrinks with the step. A ray whose miss did not shrink a hundredfold in a step (a pupil too
    aberrated for the fit) is aimed from then on by Newton steps with finite differences, its
    two neighbours traced in the same pass. Returns q, the rays leaving the stop as last
    traced and each surface's hits up to it (trace's `hits`)."""
    q = (np.zeros_like(targets) if guess is None else guess).reshape(groups, -1, 2)
    count = len(targets)
    degree = max(d for d in range(AIM_DEGREE + 1) if (d + 1) * (d + 2) // 2 <= q.shape[1])
    goal = targets.reshape(q.shape)
    centre = goal.mean(axis=1, keepdims=True)
    spread = np.maximum(np.abs(goal - centre).max(axis=(1, 2), keepdims=True), 1e-12)
    basis = monomials((goal - centre) / spread, degree)
    newton = np.zeros(count, dtype=bool)  # rays aimed by finite differences
    before = np.full(count, np.inf)
    tables = system.refraction(wavelengths_nm, 0, system.stop + 1)[0]
    per_ray = tables.take(wavelength, axis=2)  # the same in every pass
    goal_x, goal_y = np.array(targets.T)
    for step in range(iterations):
        flat, rows = q.reshape(-1, 2), np.flatnonzero(newton)
        launched, refraction = launch(*make(flat, None), wavelength), per_ray
        if len(rows):  # the finite-difference neighbours ride along in the same pass
            beside = np.concatenate([flat[rows] + [AIM_STEP, 0.0], flat[rows] + [0.0, AIM_STEP]])
            extra = launch(*make(beside, np.tile(rows, 2)), wavelength[np.tile(rows, 2)])
            launched = Rays(
                np.concatenate([launched.position, extra.position]),
                np.concatenate([launched.direction, extra.direction]),
                np.concatenate([launched.wavelength, extra.wavelength]),
                np.concatenate([launched.valid, extra.valid]),
            )
            refraction = np.concatenate([per_ray, per_ray[:, :, np.tile(rows, 2)]], axis=2)
        hits: list = []
        rays = _trace(system, launched, wavelengths_nm, refraction, 0, system.stop + 1, False, hits)
        at = rays.position[:, :2]
        x, y = hits[system.stop]
        miss = np.maximum(np.abs(x[:count] - goal_x), np.abs(y[:count] - goal_y))
        if step == iterations - 1 or np.fmax.reduce(miss, initial=0.0) < tolerance_mm:
            break
        moved = _aim_step(at[:count].reshape(q.shape), q, basis, centre, spread, degree)
        if len(rows):
            beside = at[count:].reshape(2, -1, 2)
            moved.reshape(-1, 2)[rows] = _newton_step(at[rows], beside, targets[rows], flat[rows])
        newton |= (miss > tolerance_mm) & ~(miss < 0.01 * before)
        q, before = moved, miss
    if len(rays.valid) > count:
        rays = Rays(rays.position[:count], rays.direction[:count], wavelength, rays.valid[:count])
        hits = [(x[:count], y[:count]) for x, y in hits]
    return q.reshape(-1, 2), rays, hits


def collimated_stack(
    lenses: Sequence[Lens], gaps_mm: Sequence[float], epd_mm: float
) -> OpticalSystem:
    """Lenses in a row behind a circular stop of diameter `epd_mm` at the first vertex plane."""
    if not epd_mm > 0:
        raise RetinaError(f"entrance pupil diameter must be > 0 mm, got {epd_mm}")
    stop = Surface(0.0, 0.0, epd_mm / 2, "", None, (), "stop")
    return OpticalSystem((stop, *stack(lenses, gaps_mm, 0.0)), stop=0)
