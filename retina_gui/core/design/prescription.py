"""Lens prescriptions: spherical surfaces, centre thicknesses, glasses, mechanical diameters and
the clear aperture (mm)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from retina_gui.core.errors import RetinaError


@dataclass(frozen=True)
class LensSurface:
    """One refracting surface: signed radius (inf: flat; > 0: centre after the vertex), the axial
    distance to the next surface, the material after it ("" is air) and the mechanical
    semi-diameter (the glass's edge, as the vendor's prescription gives it)."""

    radius_mm: float
    thickness_mm: float
    material: str
    semi_diameter_mm: float


MAX_LENS_MM = 10_000.0  # no catalogue lens is 10 m across or thick
# The clear aperture of a part whose data give none, as a fraction of its diameter: Thorlabs
# specifies "clear aperture > 90 % of diameter" for its mounted achromats (AC254, AC508) and its
# spherical singlets, and its Zemax files set the entrance pupil of every positive part to 90 %
# of the diameter (ENPD 45.72 mm for a 2-inch achromat).
DEFAULT_CLEAR_FRACTION = 0.9


def _surface_problem(surface: LensSurface, inner: bool) -> str | None:
    """What makes `surface` impossible (None if nothing): a zero or NaN radius, a semi-diameter
    not in (0, |radius|], a negative or non-finite thickness between surfaces, any thickness
    after the last one."""
    radius, semi, thickness = surface.radius_mm, surface.semi_diameter_mm, surface.thickness_mm
    if radius == 0 or math.isnan(radius):
        return f"radius must be non-zero (inf for flat), got {radius}"
    if not 0 < semi <= min(abs(radius), MAX_LENS_MM):
        return (
            f"semi-diameter must be > 0 and at most the radius {abs(radius):g} mm "
            f"(and {MAX_LENS_MM:g} mm), got {semi}"
        )
    if not 0 <= thickness <= (MAX_LENS_MM if inner else 0):
        return f"thickness must be in [0, {MAX_LENS_MM if inner else 0:g}] mm, got {thickness}"
    return None


@dataclass(frozen=True)
class Lens:
    """A commercial lens (singlet, cemented or air-spaced group) as its vendor specifies it."""

    part: str
    surfaces: tuple[LensSurface, ...]
    description: str = ""
    provenance: str = ""
    glass_vendors: tuple[str, ...] = ()  # the prescription's glass catalogues (Zemax GCAT)
    clear_aperture_mm: float | None = None  # the vendor's; None: DEFAULT_CLEAR_FRACTION x diameter

    def __post_init__(self) -> None:
        if len(self.surfaces) < 2:
            raise RetinaError(f"lens {self.part}: a lens needs at least two surfaces")
        if self.surfaces[-1].material:
            raise RetinaError(f"lens {self.part}: the last surface must leave the light in air")
        for number, surface in enumerate(self.surfaces):
            problem = _surface_problem(surface, inner=number < len(self.surfaces) - 1)
            if problem:
                raise RetinaError(f"lens {self.part}, surface {number}: {problem}")
        if self.clear_aperture_mm is not None and not (
            0 < self.clear_aperture_mm <= self.diameter_mm
        ):
            raise RetinaError(
                f"lens {self.part}: clear aperture must be > 0 and at most the diameter "
                f"{self.diameter_mm:g} mm, got {self.clear_aperture_mm}"
            )

    @property
    def diameter_mm(self) -> float:
        return 2 * max(s.semi_diameter_mm for s in self.surfaces)

    @property
    def clear_diameter_mm(self) -> float:
        """The clear aperture: the vendor's, else DEFAULT_CLEAR_FRACTION of the diameter."""
        if self.clear_aperture_mm is None:
            return DEFAULT_CLEAR_FRACTION * self.diameter_mm
        return self.clear_aperture_mm

    def clear_semi_diameters_mm(self) -> tuple[float, ...]:
        """Each surface's transmitting semi-diameter: its own, cut to the clear aperture."""
        half = self.clear_diameter_mm / 2
        return tuple(min(s.semi_diameter_mm, half) for s in self.surfaces)

    def full_aperture(self) -> Lens:
        """The lens transmitting to its mechanical edge (clear aperture = diameter)."""
        return replace(self, clear_aperture_mm=self.diameter_mm)

    @property
    def length_mm(self) -> float:
        """First-to-last vertex distance."""
        return sum(s.thickness_mm for s in self.surfaces[:-1])

    def flipped(self) -> Lens:
        """The same lens mounted the other way round."""
        surfaces = self.surfaces[::-1]
        thicknesses = [s.thickness_mm for s in surfaces[1:]] + [0.0]
        materials = [s.material for s in surfaces[1:]] + [""]
        return replace(
            self,
            surfaces=tuple(
                LensSurface(
                    -s.radius_mm if math.isfinite(s.radius_mm) else s.radius_mm,
                    t,
                    m,
                    s.semi_diameter_mm,
                )
                for s, t, m in zip(surfaces, thicknesses, materials, strict=True)
            ),
        )
