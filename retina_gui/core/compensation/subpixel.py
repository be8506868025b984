"""Upstream sub-pixel compensation of point sources: the three-pixel split of paper section 5.3.

For a target P0 with flux F0: pixel 1 is the pixel whose centre is nearest to P0; pixels 2 and 3
are two of its eight neighbours whose centres, with pixel 1's, form a triangle containing P0
(here: the horizontal or vertical neighbour towards P0 and the diagonal one). The intensities
solve F0 = F1 + F2 + F3 and F0 P0 = F1 P1 + F2 P2 + F3 P3, i.e. they are F0 times P0's
barycentric coordinates in that triangle: all non-negative, F1 >= F0 / 2.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import RadiometricCurve
from retina_gui.core.calibration.projection import as_points
from retina_gui.core.compensation.radiometric import radiometric_sources_dn
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.radiometry import lit_intensity_to_dn
from retina_gui.core.radiometry.radiometric_file import Radiometry


@dataclass(frozen=True)
class PixelSplit:
    """Three lit pixels per source: integer (x, y) centres and relative intensities."""

    pixels: NDArray[np.int64]  # (N, 3, 2)
    intensities: NDArray[np.float64]  # (N, 3)


def three_pixel_split(targets_px: ArrayLike, flux: ArrayLike) -> PixelSplit:
    """Solve eq. (subpixelcompensation) for each target (screen px) and flux (relative units)."""
    targets = as_points(targets_px, "point-source targets")
    flux = np.broadcast_to(np.asarray(flux, dtype=np.float64), (len(targets),))
    if np.any(flux < 0) or not np.all(np.isfinite(flux)):
        raise RetinaError("point-source fluxes must be finite and non-negative")
    nearest = np.rint(targets).astype(np.int64)
    offset = targets - nearest  # in [-0.5, 0.5]^2
    step = np.where(offset >= 0, np.int64(1), np.int64(-1))
    ax, ay = np.abs(offset[:, 0]), np.abs(offset[:, 1])
    along_x = ax >= ay  # P0 is nearer the horizontal neighbour's side of the diagonal
    pixels = np.empty((len(targets), 3, 2), np.int64)
    pixels[:, 0] = nearest
    # pixel 2: (step_x, 0) or (0, step_y) from pixel 1; pixel 3: the diagonal one
    np.add(nearest, step * np.column_stack([along_x, ~along_x]), out=pixels[:, 1])
    np.add(nearest, step, out=pixels[:, 2])
    major, minor = np.maximum(ax, ay), np.minimum(ax, ay)
    weights = np.column_stack([1 - major, major - minor, minor])  # barycentric coordinates
    return PixelSplit(pixels=pixels, intensities=weights * flux[:, None])


def _on_screen(split: PixelSplit, width: int, height: int) -> NDArray[np.bool_]:
    """Which sources have all their pixels on a width x height screen."""
    # an int64 read as uint64 is below the bound only if it is >= 0 too; the and of the few
    # columns is one vectorised pass each (numpy's all along a short axis is not)
    pixels = np.asarray(split.pixels, np.int64)
    columns = pixels.reshape(len(pixels), -1).view(np.uint64)  # x, y, x, y, ...
    bounds = np.uint64(width), np.uint64(height)
    ok = [columns[:, i] < bounds[i % 2] for i in range(columns.shape[1])]
    return np.logical_and.reduce(ok) if ok else np.ones(len(columns), np.bool_)


def _drawn_pixels(split: PixelSplit, width: int, height: int) -> tuple[NDArray, NDArray, NDArray]:
    """The flat indices (y * width + x) and intensities of the drawn sources' pixels, and the
    mask of the sources drawn (all their pixels on screen; a split may light any number of
    pixels a source)."""
    drawn = _on_screen(split, width, height)
    flat = split.pixels[..., 1] * width + split.pixels[..., 0]
    weights = split.intensities
    if not drawn.all():
        flat, weights = flat[drawn], weights[drawn]
    return flat.ravel(), weights.ravel(), drawn


class _LitSums(threading.local):
    """The calling thread's flat frame of doubles, zero between calls: a call adds the pixels'
    intensities into it, reads the sums there and clears them again. The same values as
    np.bincount's (each pixel's intensities added in their order) without zeroing, filling
    and scanning width x height doubles a call (18 MB for 1920 x 1200); frames over
    KEEP_MAX_PX take np.bincount."""

    KEEP_MAX_PX = 1 << 23

    def __init__(self) -> None:
        self.frame = np.zeros(0)

    def at(self, flat: NDArray, weights: NDArray, size: int) -> NDArray[np.float64]:
        """np.bincount(flat, weights, size)[flat]."""
        if size > self.KEEP_MAX_PX:
            return np.bincount(flat, weights, size)[flat]
        if self.frame.size != size:
            self.frame = np.zeros(size)
        frame = self.frame
        try:
            np.add.at(frame, flat, weights)
            return frame[flat]
        finally:
            frame[flat] = 0.0


_LIT_SUMS = _LitSums()


def accumulate(split: PixelSplit, width: int, height: int) -> tuple[NDArray[np.float64], NDArray]:
    """Relative-intensity image of the split sources; sources with a pixel off-screen are left out.

    Returns the image and a mask of the sources that were drawn.
    """
    flat, weights, drawn = _drawn_pixels(split, width, height)
    return np.bincount(flat, weights, width * height).reshape(height, width), drawn


def render_point_sources(
    targets_px: ArrayLike,
    flux: ArrayLike,
    width: int,
    height: int,
    curve: RadiometricCurve,
    radiometry: Radiometry | None = None,
) -> tuple[NDArray[np.integer], NDArray[np.bool_]]:
    """Display frame (DN) of point sources at sub-pixel screen positions; and the drawn mask.

    With a measured `radiometry`, each lit pixel's intensity is divided by its relative emission
    and mapped through the measured response instead of `curve`, each source's rounding carried
    from pixel to pixel (radiometric.radiometric_sources_dn); without, today's frame."""
    split = three_pixel_split(targets_px, flux)
    if radiometry is not None:
        drawn = _on_screen(split, width, height)
        shape = (height, width)
        frame = radiometric_sources_dn(split.pixels, split.intensities, drawn, shape, radiometry)
        return frame, drawn
    lit, weights, drawn = _drawn_pixels(split, width, height)
    # the sums are needed at the lit pixels only: summed and read there
    sums = _LIT_SUMS.at(lit, weights, width * height)
    return lit_intensity_to_dn(lit, sums, (height, width), curve), drawn
