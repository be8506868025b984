"""The panel's emission non-uniformity: each screen pixel's emission relative to its neighbours'.

An OLED's pixels differ by a few percent in emission (a fixed pattern). The map covers a
rectangle of the screen (origin x0, y0, an (H, W) float32 array) with each value's standard
uncertainty; pixels outside it are 1 (nominal), as are pixels inside it that could not be measured
(their sigma is then the panel's spread).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import check_array, scalar

ADVICE = "measure the emission map again (`retina radiometry`)"
MAX_SIDE_PX = 100_000
MAX_RELATIVE = 10.0  # no pixel of a working panel emits 10 x (or a tenth of) its neighbours
ARRAYS = ("emission_origin_px", "emission", "emission_sigma")


@dataclass(frozen=True, eq=False)
class EmissionMap:
    """Relative emission of the screen pixels [y0:y0+H, x0:x0+W] and its 1-sigma."""

    x0: int
    y0: int
    values: NDArray[np.float32]
    sigma: NDArray[np.float32]

    def __post_init__(self) -> None:
        values, sigma = (np.asarray(a, dtype=np.float32) for a in (self.values, self.sigma))
        if values.ndim != 2 or values.shape != sigma.shape or min(values.shape) < 1:
            raise RetinaError(
                f"emission map: values {values.shape} and sigma {sigma.shape} must be one (H, W) "
                f"shape; {ADVICE}"
            )
        if not (np.all(np.isfinite(values)) and np.all(values > 0) and np.all(sigma >= 0)):
            raise RetinaError(f"emission map: values must be finite and > 0, sigma >= 0; {ADVICE}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "sigma", sigma)

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    def at(self, xy_px: NDArray) -> NDArray[np.float64]:
        """Relative emission of the screen pixels nearest these (x, y) points (1 outside)."""
        cols, rows = np.rint(np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)).T
        cols, rows = cols - self.x0, rows - self.y0
        height, width = self.values.shape
        inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        out = np.ones(len(cols))
        out[inside] = self.values[rows[inside].astype(np.int64), cols[inside].astype(np.int64)]
        return out

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays that store the map (see emission_from_arrays)."""
        return {
            "emission_origin_px": np.array([self.x0, self.y0], dtype=np.int64),
            "emission": self.values,
            "emission_sigma": self.sigma,
        }


def emission_from_arrays(arrays: dict[str, np.ndarray], path: Path | str) -> EmissionMap:
    """An EmissionMap from `to_arrays` output read from `path`, checked; RetinaError naming the
    file and the array otherwise."""
    unknown = sorted(set(arrays) - set(ARRAYS))
    missing = [name for name in ARRAYS if name not in arrays]
    if unknown or missing:
        raise RetinaError(
            f"{path}: the emission map holds arrays {sorted(arrays)}, expected {list(ARRAYS)}; "
            f"{ADVICE}"
        )
    origin = check_array(path, ARRAYS[0], arrays[ARRAYS[0]], "iu", (2,), minimum=0, advice=ADVICE)
    values = check_array(path, ARRAYS[1], arrays[ARRAYS[1]], "f", (None, None), advice=ADVICE)
    sigma = check_array(path, ARRAYS[2], arrays[ARRAYS[2]], "f", values.shape, advice=ADVICE)
    low, high = 1.0 / MAX_RELATIVE, MAX_RELATIVE
    if values.min() < low or values.max() > high or not 0 <= sigma.min() <= sigma.max() <= high:
        raise RetinaError(
            f"{path}: the emission map holds values outside {low:g}..{high:g} x the nominal "
            f"emission (or uncertainties outside 0..{high:g}), unlike any panel; {ADVICE}"
        )
    x0, y0 = (int(scalar(path, ARRAYS[0], v, "iu")) for v in origin)
    if min(values.shape) < 1 or max(x0 + values.shape[1], y0 + values.shape[0]) > MAX_SIDE_PX:
        raise RetinaError(
            f"{path}: the emission map ({values.shape[1]} x {values.shape[0]} px at {x0}, {y0}) "
            f"is empty or beyond any screen ({MAX_SIDE_PX} px); {ADVICE}"
        )
    return EmissionMap(x0, y0, values, sigma)


def fits_screen(emission: EmissionMap, width: int, height: int) -> bool:
    """Whether the map's rectangle lies on a width x height px screen."""
    rows, cols = emission.shape
    return emission.x0 + cols <= width and emission.y0 + rows <= height
