"""The display's measured DN -> relative radiance curve: a monotone, shape-preserving spline.

Knots are measured DN levels with their relative radiance (black subtracted, 1 at DN max) and
its standard uncertainty. Between knots the curve is a PCHIP in log(DN)-log(radiance), which is
monotone and reproduces a power law (a gamma curve) exactly; below the first knot it continues
the first segment's power law down to 0 at DN 0. It offers RadiometricCurve's interface
(hardware.base.DisplayCurve), so it replaces the nominal gamma wherever a curve is taken.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator

from hardware.base import DisplayCurve
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields

MAX_BIT_DEPTH = 16
INVERSE_STEPS_PER_DN = 8  # the inverse is tabulated at 1/8 DN, then rounded to whole DN
ADVICE = "measure the display response again (`retina radiometry`)"


@dataclass(frozen=True, eq=False)
class DisplayResponse:
    """A measured display curve: knots (DN, relative radiance, its 1-sigma) and the bit depth."""

    bit_depth: int
    knots_dn: NDArray[np.float64]
    knots_radiance: NDArray[np.float64]
    knots_sigma: NDArray[np.float64]

    def __post_init__(self) -> None:
        problem = _problem(self.bit_depth, self.knots_dn, self.knots_radiance, self.knots_sigma)
        if problem:
            raise RetinaError(f"display response: {problem}; {ADVICE}")
        for name in ("knots_dn", "knots_radiance", "knots_sigma"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))

    @property
    def dn_max(self) -> int:
        return (1 << self.bit_depth) - 1

    @cached_property
    def _log_spline(self) -> PchipInterpolator:
        return PchipInterpolator(np.log(self.knots_dn), np.log(self.knots_radiance))

    @cached_property
    def _first_slope(self) -> float:
        """The power of the first segment (continued below the first knot)."""
        dn, rad = self.knots_dn[:2], self.knots_radiance[:2]
        return float(np.log(rad[1] / rad[0]) / np.log(dn[1] / dn[0]))

    def radiance(self, dn: np.ndarray | float) -> np.ndarray:
        """Relative radiance of these DN (clipped to 0..DN max): 0 at DN 0, 1 at DN max."""
        level = np.clip(np.asarray(dn, dtype=np.float64), 0.0, self.dn_max)
        out = np.zeros(level.shape)
        first = self.knots_dn[0]
        above = level >= first
        out[above] = np.exp(self._log_spline(np.log(level[above])))
        below = (level > 0) & ~above
        out[below] = self.knots_radiance[0] * (level[below] / first) ** self._first_slope
        out[level == self.dn_max] = 1.0  # exactly, whatever the logarithms round to
        return out

    @cached_property
    def _inverse_table(self) -> tuple[np.ndarray, np.ndarray]:
        dn = np.linspace(0.0, self.dn_max, self.dn_max * INVERSE_STEPS_PER_DN + 1)
        return self.radiance(dn), dn

    def dn_for(self, intensity: np.ndarray | float) -> np.ndarray:
        """The DN (rounded) whose measured radiance is the relative intensity, clipped to [0, 1]."""
        radiance, dn = self._inverse_table
        wanted = np.clip(np.asarray(intensity, dtype=np.float64), 0.0, 1.0)
        level = np.interp(wanted, radiance, dn)
        return np.rint(level).astype(np.uint8 if self.bit_depth <= 8 else np.uint16)

    def deviation_from(self, curve: DisplayCurve, dn_from: int = 10) -> float:
        """Largest relative difference |self / curve - 1| over DN dn_from..DN max."""
        dn = np.arange(dn_from, self.dn_max + 1, dtype=np.float64)
        return float(np.max(np.abs(self.radiance(dn) / curve.radiance(dn) - 1.0)))

    def to_dict(self) -> dict:
        return {
            "bit_depth": self.bit_depth,
            "knots_dn": self.knots_dn.tolist(),
            "knots_radiance": self.knots_radiance.tolist(),
            "knots_sigma": self.knots_sigma.tolist(),
        }


def _problem(bit_depth: Any, dn: Any, radiance: Any, sigma: Any) -> str | None:
    """What is wrong with these knots (None: a valid curve)."""
    if not isinstance(bit_depth, int | np.integer) or not 1 <= bit_depth <= MAX_BIT_DEPTH:
        return f"bit_depth must be a whole number in 1..{MAX_BIT_DEPTH}, got {bit_depth!r}"
    dn_max = (1 << int(bit_depth)) - 1
    try:
        dn, radiance, sigma = (np.asarray(a, dtype=np.float64) for a in (dn, radiance, sigma))
    except (TypeError, ValueError):
        return "knots must be arrays of numbers"
    if dn.ndim != 1 or len(dn) < 2 or radiance.shape != dn.shape or sigma.shape != dn.shape:
        return "knots_dn, knots_radiance and knots_sigma must be equal-length lists of >= 2"
    if not all(np.all(np.isfinite(a)) for a in (dn, radiance, sigma)):
        return "knots must be finite numbers"
    if np.any(dn != np.rint(dn)) or dn[0] < 1 or dn[-1] != dn_max or np.any(np.diff(dn) <= 0):
        return f"knots_dn must be increasing whole DN in 1..{dn_max}, ending at {dn_max}"
    if radiance[0] <= 0 or radiance[-1] != 1.0 or np.any(np.diff(radiance) <= 0):
        return "knots_radiance must increase from above 0 to exactly 1 at DN max (monotone)"
    if np.any(sigma < 0):
        return "knots_sigma must be >= 0"
    return None


def response_from_dict(data: Any, path: Path | str, where: str = "response") -> DisplayResponse:
    """A DisplayResponse from `to_dict` output; RetinaError naming the file and key otherwise."""
    fields = Fields(Path(path), where, data, ADVICE)
    bit_depth = fields.get("bit_depth", int)
    arrays = [fields.array(key, (None,)) for key in ("knots_dn", "knots_radiance", "knots_sigma")]
    fields.done()
    problem = _problem(bit_depth, *arrays)
    if problem:
        raise RetinaError(f"{path}: '{where}': {problem}; {ADVICE}")
    return DisplayResponse(bit_depth, *arrays)
