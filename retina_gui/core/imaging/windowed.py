"""Windowed centroids of point sources: Gaussian-weighted first moments, iterated to their fixed
point (the windowed positions of SExtractor, XWIN_IMAGE), with the window the frame's own PSF.

A box-window centroid weighs every pixel of its box alike, so a faint star's position carries the
noise of all the box's empty pixels. Weighting by a Gaussian of the PSF's width keeps the pixels
that hold the light and, at the fixed point sum w (I - B)(x - x_c) = 0, stays unbiased for any
symmetric spot. The PSF's width is measured on the frame (adaptive second moments of its bright
spots), so nothing is assumed of the optics.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from retina_gui.core.imaging.centroids import Spots, background_map, windows

PSF_SNR = 30.0  # spots this bright measure the PSF's width
DEFAULT_SIGMA_PX = 1.5  # the window's sigma when the frame has too few such spots
ITERATIONS = 16
CONVERGED_PX = 1e-4


@dataclass(frozen=True)
class WindowedSpots:
    """Spots at their windowed centroids, each with its 1-sigma error per axis from the frame's
    noise (NaN where the window would leave the frame and the spot keeps its own centroid)."""

    spots: Spots
    sigma_px: NDArray[np.float64]
    psf_sigma_px: float


def _inside(xy: NDArray[np.float64], radius: int, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """Whether a window of this radius about each rounded position (and one pixel of motion)
    lies inside the frame."""
    centres = np.rint(xy)
    height, width = shape
    return np.all((centres - radius - 1 >= 0) & (centres + radius + 1 < [width, height]), axis=1)


def _offsets(
    xy: NDArray[np.float64], radius: int
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Integer window centres and each window pixel's offset (dx, dy) from its position."""
    centres = np.rint(xy).astype(np.int64)
    grid = np.arange(-radius, radius + 1, dtype=np.float64)
    dx = grid[None, None, :] + (centres[:, 0] - xy[:, 0])[:, None, None]
    dy = grid[None, :, None] + (centres[:, 1] - xy[:, 1])[:, None, None]
    return centres, dx, dy


def psf_sigma_px(residual: NDArray[np.float32], spots: Spots, radius: int = 6) -> float | None:
    """The frame's PSF sigma (px): the median over its bright spots of the sigma that adaptive
    (Gaussian-weighted, self-consistent) second moments give; None with fewer than three."""
    xy = spots.xy_px[(spots.snr >= PSF_SNR) & _inside(spots.xy_px, radius, residual.shape)]
    if len(xy) < 3:
        return None
    centres, dx, dy = _offsets(xy, radius)
    patch = windows(residual, centres, radius)
    r2 = dx**2 + dy**2
    sigma = np.full(len(xy), 2.0)
    for _ in range(ITERATIONS):
        weight = np.exp(-r2 / (2 * sigma[:, None, None] ** 2)) * patch
        # a Gaussian PSF of sigma_p seen through a Gaussian window of sigma_w has weighted second
        # moment s^2 per axis with 1/s^2 = 1/sigma_p^2 + 1/sigma_w^2; iterate sigma_w = sigma_p
        s2 = (weight * r2).sum(axis=(1, 2)) / np.maximum(weight.sum(axis=(1, 2)), 1e-12) / 2
        inverse = 1 / np.maximum(s2, 1e-6) - 1 / sigma**2
        sigma = np.sqrt(1 / np.clip(inverse, 1 / (radius**2), None))
    return float(np.median(sigma))


def windowed_centroids(
    image: NDArray, spots: Spots, sigma_px: float | None = None
) -> WindowedSpots:
    """The spots at their windowed centroids (a Gaussian window of the frame's PSF sigma, or
    `sigma_px`), with each position's noise: at the fixed point, var = 4 s^2 sum w^2 dx^2 /
    (sum w I)^2 per axis for background noise s (as SExtractor's ERRX2WIN)."""
    residual = np.subtract(image, background_map(image), dtype=np.float32)
    sigma = sigma_px or psf_sigma_px(residual, spots) or DEFAULT_SIGMA_PX
    radius = int(np.ceil(3 * sigma))
    xy = spots.xy_px.copy()
    error = np.full(len(xy), np.nan)
    live = np.flatnonzero(_inside(xy, radius, residual.shape))
    for _ in range(ITERATIONS):
        centres, dx, dy = _offsets(xy[live], radius)
        window = np.exp(-(dx**2 + dy**2) / (2 * sigma**2))
        weight = window * windows(residual, centres, radius)
        total = weight.sum(axis=(1, 2))
        # SExtractor's step: twice the weighted first moment (exact in one step for a Gaussian)
        moment = np.column_stack([(weight * dx).sum(axis=(1, 2)), (weight * dy).sum(axis=(1, 2))])
        step = np.clip(2 * moment / np.where(total > 0, total, np.inf)[:, None], -1.0, 1.0)
        xy[live] += step
        spread = (window**2 * (dx**2 + dy**2)).sum(axis=(1, 2)) / 2  # per axis
        error[live] = 2 * spots.noise_dn * np.sqrt(spread) / np.where(total > 0, total, np.nan)
        live = live[(total > 0) & _inside(xy[live], radius, residual.shape)]
        if not live.size or np.abs(step).max() < CONVERGED_PX:
            break
    # a window that left the frame, or held no light, gives no windowed position
    lost = np.ones(len(xy), bool)
    lost[live] = False
    xy[lost], error[lost] = spots.xy_px[lost], np.nan
    return WindowedSpots(dataclasses.replace(spots, xy_px=xy), error, float(sigma))
