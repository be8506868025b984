"""A vectorised sequential ray tracer: spherical surfaces and ideal (paraxial) lenses along z.

Every ray carries its wavelength, so a whole spot diagram (fields x wavelengths x pupil samples)
is one pass of numpy arithmetic per surface. Positions in mm, directions as unit vectors, z along
the light. Rays that miss a surface, totally reflect or leave a clear aperture are flagged invalid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.design.glass import refractive_index
from retina_gui.core.design.prescription import Lens
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.lens_systems import compose, free_space, refraction, thin_lens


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
    _index_cache: dict = field(default_factory=dict, compare=False, repr=False)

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

    def paraxial_matrix(self, wavelength_nm: float, first: int = 0, last: int | None = None):
        """ABCD matrix (y, n u) from surface `first` to surface `last` (inclusive)."""
        last = len(self.surfaces) - 1 if last is None else last
        n = self.indices([wavelength_nm])[:, 0]
        elements = []
        for i in range(first, last + 1):
            s = self.surfaces[i]
            if i > first:
                elements.append(free_space(s.z_mm - self.surfaces[i - 1].z_mm, n[i]))
            if s.focal_mm is not None:
                elements.append(thin_lens(s.focal_mm))
            elif s.curvature != 0:
                elements.append(refraction(1 / s.curvature, n[i], n[i + 1]))
        return compose(*elements) if elements else np.eye(2)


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
    direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    wavelength = np.asarray(wavelength, dtype=np.intp)
    return Rays(origin.copy(), direction, wavelength, np.ones(len(origin), dtype=bool))


def trace(
    system: OpticalSystem,
    rays: Rays,
    wavelengths_nm: Sequence[float],
    last: int | None = None,
    clip: bool = True,
    hits: list | None = None,
) -> Rays:
    """Trace `rays` through the surfaces up to index `last` (inclusive, default all); `hits`, if
    given, receives each surface's (N, 2) transverse ray positions, in surface order."""
    n_all = system.indices(wavelengths_nm)
    p, k, valid = rays.position.copy(), rays.direction.copy(), rays.valid.copy()
    stop = len(system.surfaces) if last is None else last + 1
    with np.errstate(invalid="ignore", divide="ignore"):
        for i, s in enumerate(system.surfaces[:stop]):
            rel = p - np.array([0.0, 0.0, s.z_mm])
            c = s.curvature if s.focal_mm is None else 0.0
            # intersection with c |q|^2 - 2 q_z = 0 along q = rel + t k (root nearest the vertex)
            big_c = c * np.einsum("ij,ij->i", rel, rel) - 2 * rel[:, 2]
            b = c * np.einsum("ij,ij->i", rel, k) - k[:, 2]
            disc = b * b - c * big_c
            t = -big_c / (b - np.sqrt(disc))
            valid &= disc >= 0
            p = p + t[:, None] * k
            r2 = p[:, 0] ** 2 + p[:, 1] ** 2
            if hits is not None:
                hits.append(p[:, :2])
            if clip:
                valid &= r2 <= (s.semi_diameter_mm * (1 + 1e-9)) ** 2
            if s.focal_mm is not None:  # ideal lens: tangents change by -height/f
                slope = k[:, :2] / k[:, 2:3] - p[:, :2] / s.focal_mm
                k = np.column_stack([slope, np.ones(len(p))])
                k /= np.linalg.norm(k, axis=1, keepdims=True)
                continue
            n1, n2 = n_all[i, rays.wavelength], n_all[i + 1, rays.wavelength]
            if c == 0 and np.array_equal(n1, n2):
                continue
            normal = np.column_stack([-c * p[:, 0], -c * p[:, 1], 1 - c * (p[:, 2] - s.z_mm)])
            mu = n1 / n2
            cos_i = np.einsum("ij,ij->i", k, normal)
            root = 1 - mu**2 * (1 - cos_i**2)
            valid &= root >= 0
            k = mu[:, None] * k + (np.sqrt(root) - mu * cos_i)[:, None] * normal
    valid &= np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(k), axis=1)
    return Rays(p, k, rays.wavelength, valid)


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
    return PupilSampling(points, np.repeat(weights / 2 / arms, arms), label, rings, arms)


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


def aim_rays(
    system: OpticalSystem,
    make: Callable[[NDArray], tuple[NDArray, NDArray]],
    targets: NDArray[np.float64],
    wavelength: NDArray[np.intp],
    wavelengths_nm: Sequence[float],
    guess: NDArray[np.float64] | None = None,
    iterations: int = 12,
    tolerance_mm: float = 1e-9,
) -> NDArray[np.float64]:
    """Ray aiming: launch parameters q (N, 2) with `make(q)` -> (origins, directions) whose rays
    cross the stop surface at `targets` (N, 2), by Newton steps with a finite-difference Jacobian
    (clear apertures ignored while aiming, as optical design codes do)."""
    q = np.zeros_like(targets) if guess is None else guess.copy()
    step = 1e-6

    def stop_xy(params: NDArray) -> NDArray:
        rays = launch(*make(params), wavelength)
        return trace(system, rays, wavelengths_nm, last=system.stop, clip=False).position[:, :2]

    for _ in range(iterations):
        f0 = stop_xy(q) - targets
        if np.nanmax(np.abs(f0), initial=0.0) < tolerance_mm:
            break
        jx = (stop_xy(q + [step, 0.0]) - targets - f0) / step
        jy = (stop_xy(q + [0.0, step]) - targets - f0) / step
        det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
        dq0 = -(jy[:, 1] * f0[:, 0] - jy[:, 0] * f0[:, 1]) / det
        dq1 = -(-jx[:, 1] * f0[:, 0] + jx[:, 0] * f0[:, 1]) / det
        q = q + np.nan_to_num(np.column_stack([dq0, dq1]))
    return q


def collimated_stack(
    lenses: Sequence[Lens], gaps_mm: Sequence[float], epd_mm: float
) -> OpticalSystem:
    """Lenses in a row behind a circular stop of diameter `epd_mm` at the first vertex plane."""
    if not epd_mm > 0:
        raise RetinaError(f"entrance pupil diameter must be > 0 mm, got {epd_mm}")
    stop = Surface(0.0, 0.0, epd_mm / 2, "", None, (), "stop")
    return OpticalSystem((stop, *stack(lenses, gaps_mm, 0.0)), stop=0)
