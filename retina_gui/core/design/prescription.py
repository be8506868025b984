"""Lens prescriptions: spherical surfaces, centre thicknesses, glasses and clear apertures (mm)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from retina_gui.core.errors import RetinaError


@dataclass(frozen=True)
class LensSurface:
    """One refracting surface: signed radius (inf: flat; > 0: centre after the vertex), the axial
    distance to the next surface, the material after it ("" is air) and the clear semi-diameter."""

    radius_mm: float
    thickness_mm: float
    material: str
    semi_diameter_mm: float


@dataclass(frozen=True)
class Lens:
    """A commercial lens (singlet, cemented or air-spaced group) as its vendor specifies it."""

    part: str
    surfaces: tuple[LensSurface, ...]
    description: str = ""
    provenance: str = ""
    glass_vendors: tuple[str, ...] = ()  # the prescription's glass catalogues (Zemax GCAT)

    def __post_init__(self) -> None:
        if len(self.surfaces) < 2:
            raise RetinaError(f"lens {self.part}: a lens needs at least two surfaces")
        if self.surfaces[-1].material:
            raise RetinaError(f"lens {self.part}: the last surface must leave the light in air")
        for number, surface in enumerate(self.surfaces):
            if surface.radius_mm == 0 or not surface.semi_diameter_mm > 0:
                raise RetinaError(
                    f"lens {self.part}, surface {number}: radius must be non-zero (inf for flat) "
                    f"and semi-diameter > 0, got {surface.radius_mm} and {surface.semi_diameter_mm}"
                )
            if number < len(self.surfaces) - 1 and not surface.thickness_mm >= 0:
                raise RetinaError(f"lens {self.part}, surface {number}: negative thickness")

    @property
    def diameter_mm(self) -> float:
        return 2 * max(s.semi_diameter_mm for s in self.surfaces)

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
