"""Spot detection and centroiding of point patterns in camera frames (paper section 5.2).

Background map (cell medians, bilinearly interpolated), noise from the median absolute deviation,
threshold at k sigma, connected components (OpenCV), then an intensity-weighted centroid on the
background-subtracted window around each component. Saturated, merged (too large or elongated)
and edge-clipped spots are rejected with their reason, never silently dropped.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from retina_gui.core.errors import RetinaError

MAD_TO_SIGMA = 1.4826
REJECT_REASONS = ("saturated", "merged", "edge", "small")
NOISE_STRIDE = 3  # the noise is estimated on every third pixel of every third row
# a median of at least BRACKET_MIN_VALUES values is read from the values between the quantiles
# 0.5 -/+ BRACKET_MARGIN of a subsample of about BRACKET_SAMPLE of them
BRACKET_MIN_VALUES = 1 << 16
BRACKET_SAMPLE = 1 << 14
BRACKET_MARGIN = 0.015  # 4 standard errors of the subsample's median
BRACKET_CHUNK = 1 << 18  # values counted while they stay in the cache (1 MB of float32)


class _FrameBuffers(threading.local):
    """The calling thread's full-frame scratch arrays (9 bytes a pixel: background, mask and
    labels), kept while frames keep their size: a stream of frames then allocates nothing large
    per frame (fresh arrays of a few MB are page-faulted in again and again once the allocator
    gives them back to the system, which took a third of the time). Frames over KEEP_MAX_PX
    get fresh arrays."""

    KEEP_MAX_PX = 1 << 24

    def get(self, name: str, shape: tuple[int, ...], dtype) -> NDArray:
        if np.prod(shape) > self.KEEP_MAX_PX:
            return np.empty(shape, dtype)
        array = self.__dict__.get(name)
        if array is None or array.shape != shape or array.dtype != np.dtype(dtype):
            array = self.__dict__[name] = np.empty(shape, dtype)
        return array


_BUFFERS = _FrameBuffers()


@dataclass(frozen=True)
class Spots:
    """Accepted spots (centroids in camera pixels, OpenCV convention) and the rejected ones."""

    xy_px: NDArray[np.float64]  # (N, 2)
    flux_dn: NDArray[np.float64]  # background-subtracted sum over the window
    peak_dn: NDArray[np.float64]  # brightest raw pixel
    area_px: NDArray[np.int64]  # pixels above threshold
    snr: NDArray[np.float64]  # flux / (noise sqrt(window pixels)): background-limited SNR
    background_dn: float
    noise_dn: float
    rejected_xy_px: NDArray[np.float64]  # (M, 2)
    rejected_reason: NDArray[np.str_]  # (M,), one of REJECT_REASONS

    def __len__(self) -> int:
        return len(self.xy_px)


def fast_median(values: NDArray, overwrite_input: bool = False) -> NDArray:
    """np.median along the last axis, the same values, in a fraction of its time.

    np.median selects several ranks at once (the two middle ones and, for floats, the last one
    to find NaNs), which numpy does by a slow generic selection; one rank at a time takes its
    vectorised (SIMD) selection, for 32- and 64-bit values. The lower middle of an even count is
    then the largest value below the upper one, and a NaN anywhere gives NaN, as in np.median.
    `overwrite_input` lets the selection reorder `values` in place instead of copying them.
    A long 1-D input is selected from its bracket instead (see `_bracketed_middle`).
    """
    values = np.asarray(values)
    if values.dtype != _selectable(values.dtype):
        values, overwrite_input = values.astype(np.int32), True  # a copy of our own
    n = values.shape[-1]
    half = n // 2
    if values.ndim == 1 and n >= BRACKET_MIN_VALUES:
        middle = _bracketed_middle(values)
        if middle is not None:
            return np.mean(middle)
    if overwrite_input:
        values.partition(half, axis=-1)
        part = values
    else:
        part = np.partition(values, half, axis=-1)
    upper = part[..., half : half + 1]
    middle = (
        upper if n % 2 else np.concatenate([part[..., :half].max(-1, keepdims=True), upper], -1)
    )
    result = np.mean(middle, axis=-1)  # np.median's own mean of the middle value(s)
    if values.dtype.kind == "f":  # NaNs select as the largest values
        result = np.where(np.isnan(part[..., half:].max(axis=-1)), np.nan, result)
    return result[()]


def _selectable(dtype: np.dtype) -> np.dtype:
    """The dtype values of `dtype` take for numpy's SIMD selection: int32 for narrower ints."""
    narrow = dtype.kind == "b" or (dtype.kind in "iu" and dtype.itemsize < 4)
    return np.dtype(np.int32) if narrow else dtype


def _bracketed_middle(values: NDArray) -> NDArray | None:
    """The middle value(s) of a long 1-D array (NaN if it holds one), or None where a subsample's
    bracket of the median misses it.

    numpy's SIMD selection slows by 10-20x on many equal or nearly sorted values (the smooth
    background map of a dark frame: 90-190 ms for 3 Mpx against 7 ms for noise). Instead the
    values between two quantiles of a subsample (a few % of them) are sorted, and the middle
    ranks read there once the values below the bracket are counted: one pass from memory.
    """
    n, half = len(values), len(values) // 2
    # scattered by a multiplicative hash: a strided sample of a smooth map is biased
    picks = np.arange(min(n, BRACKET_SAMPLE), dtype=np.int64) * 2654435761 % n
    sample = np.sort(values[picks])
    margin = int(BRACKET_MARGIN * len(sample)) + 1
    centre = len(sample) // 2
    low, high = sample[max(0, centre - margin)], sample[min(len(sample) - 1, centre + margin)]
    floats = values.dtype.kind == "f"
    if floats and np.isnan(high):  # NaNs sort last: one in the sample at least
        return np.full(1, np.nan, values.dtype)
    # a chunk at a time, each read once from memory: the values below the bracket, those inside
    # (kept unless the bracket is one value, which many pixels share: a dark frame's background)
    below, within, parts = 0, 0, []
    inside = np.empty(min(n, BRACKET_CHUNK), np.bool_)
    upper = np.empty_like(inside)
    for start in range(0, n, BRACKET_CHUNK):
        chunk = values[start : start + BRACKET_CHUNK]
        if floats and np.isnan(chunk.max()):  # the maximum propagates NaNs
            return np.full(1, np.nan, values.dtype)
        ge = np.greater_equal(chunk, low, out=inside[: len(chunk)])
        below += len(chunk) - np.count_nonzero(ge)
        ge &= np.less_equal(chunk, high, out=upper[: len(chunk)])
        within += np.count_nonzero(ge)
        if low != high:
            parts.append(chunk[ge])
    ranks = np.array([half] if n % 2 else [half - 1, half]) - below
    if ranks[0] < 0 or ranks[-1] >= within:
        return None
    if low == high:
        return np.full(len(ranks), low)
    return np.sort(np.concatenate(parts))[ranks]


def background_map(
    image: NDArray, cell_px: int = 64, out: NDArray[np.float32] | None = None
) -> NDArray[np.float32]:
    """Smooth background: the median of each cell_px square (every other pixel of it),
    bilinearly interpolated (into `out` if given)."""
    height, width = image.shape
    ny, nx = max(height // cell_px, 1), max(width // cell_px, 1)
    cropped = image[: ny * (height // ny), : nx * (width // nx)]
    cells = cropped.reshape(ny, height // ny, nx, width // nx)[:, ::2, :, ::2]
    # our copy, a row a cell, in the type the selection takes: one copy, in C order (numpy's
    # default keeps the strided layout, and the reshape to rows copied it again, 4 ms)
    cells = np.array(cells.transpose(0, 2, 1, 3), _selectable(image.dtype), order="C")
    cells = cells.reshape(ny, nx, -1)
    medians = fast_median(cells, overwrite_input=True).astype(np.float32)
    return cv2.resize(medians, (width, height), dst=out, interpolation=cv2.INTER_LINEAR)


def noise_sigma(residual: NDArray[np.float32], stride: int = NOISE_STRIDE) -> float:
    """Robust noise sigma of a background-subtracted image (MAD on a strided subsample)."""
    return _mad_sigma(residual[::stride, ::stride].flatten())


def _mad_sigma(sample: NDArray[np.float32]) -> float:
    """MAD_TO_SIGMA x the median absolute deviation of a 1-D sample (reordered and overwritten)."""
    centre = fast_median(sample, overwrite_input=True)
    np.abs(np.subtract(sample, centre, out=sample), out=sample)
    return float(MAD_TO_SIGMA * fast_median(sample, overwrite_input=True))


def _residual(image: NDArray, background: NDArray[np.float32]) -> NDArray[np.float32]:
    """image - background in float32 (the image cast to float32 first), of any slice of both."""
    return np.subtract(image, background, dtype=np.float32)


def _above(
    image: NDArray, background: NDArray[np.float32], threshold: float, band_rows: int = 64
) -> NDArray[np.bool_]:
    """The mask residual > threshold, a band of rows at a time: no full-frame float copy."""
    height, width = image.shape
    mask = _BUFFERS.get("mask", (height, width), np.bool_)
    scratch = np.empty((min(band_rows, height), width), np.float32)
    for top in range(0, height, band_rows):
        rows = slice(top, top + band_rows)
        band = scratch[: min(band_rows, height - top)]
        np.subtract(image[rows], background[rows], out=band, dtype=np.float32)
        np.greater(band, threshold, out=mask[rows])
    return mask


def _components(mask: NDArray[np.uint8]) -> tuple[NDArray, NDArray, NDArray[np.float64]]:
    """Area, extent (the larger bounding-box side) and centroid of each 8-connected component of
    `mask`, label 0 (the background) left out: the figures of cv2.connectedComponentsWithStats,
    bit for bit, summed over the lit pixels only (its statistics visit every pixel of the frame,
    the background's too, which took 2-3x the labelling itself; in parallel, on one core, 8x)."""
    # 16-bit labels where they cannot overflow (no more provisional labels than lit pixels):
    # half the memory, and OpenCV labels them on one thread (its parallel pass, on one core,
    # took longer)
    wide = cv2.countNonZero(mask) >= np.iinfo(np.uint16).max
    labels = _BUFFERS.get("labels", mask.shape, np.int32 if wide else np.uint16)
    # Grana's block-based labelling: the same components as the default, numbered the same
    count, labels = cv2.connectedComponentsWithAlgorithm(
        mask, 8, cv2.CV_32S if wide else cv2.CV_16U, cv2.CCL_GRANA, labels=labels
    )
    if count == 1:
        return np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros((0, 2))
    lit = cv2.findNonZero(mask).reshape(-1, 2)
    x, y = lit[:, 0], lit[:, 1]
    label = labels[y, x]
    area = np.bincount(label, minlength=count)
    # integer sums, exact in float64 as OpenCV's are in uint64, divided as OpenCV divides them
    seeds = np.column_stack([np.bincount(label, x, count), np.bincount(label, y, count)])
    seeds /= np.maximum(area, 1)[:, None]
    sides = []
    for coordinate in (x, y):
        low = np.full(count, np.iinfo(np.int32).max, np.int32)
        high = np.zeros(count, np.int32)
        np.minimum.at(low, label, coordinate)
        np.maximum.at(high, label, coordinate)
        sides.append(high - low + 1)
    return area[1:], np.maximum(*sides)[1:], seeds[1:]


def windows(image: NDArray, centres: NDArray[np.int64], radius: int) -> NDArray:
    """(N, 2r+1, 2r+1) windows of `image` centred on integer (x, y) centres (all inside)."""
    side = 2 * radius + 1
    if len(centres) == 0:  # the frame may be smaller than one window
        return np.zeros((0, side, side), image.dtype)
    every_window = np.lib.stride_tricks.sliding_window_view(image, (side, side))  # no copy
    return every_window[centres[:, 1] - radius, centres[:, 0] - radius]


def _centroid(patch: NDArray, offsets: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Flux and intensity-weighted centroid offsets (dx, dy) of each window (the first moments
    from the windows' column and row sums, in float64)."""
    flux = patch.sum(axis=(1, 2))
    safe = np.where(flux > 0, flux, 1.0)
    dx = patch.sum(axis=1, dtype=np.float64) @ offsets / safe
    dy = patch.sum(axis=2, dtype=np.float64) @ offsets / safe
    return flux, dx, dy


def _elongation(patch: NDArray, dx: NDArray, dy: NDArray, offsets: NDArray) -> NDArray:
    """Axis ratio of each window's second moments (of its positive pixels) about (dx, dy)."""
    positive = np.clip(patch, 0, None)
    total = np.maximum(positive.sum(axis=(1, 2)), 1e-12)
    ox = offsets[None, :] - dx[:, None]  # (N, side)
    oy = offsets[None, :] - dy[:, None]
    mxx = np.einsum("nx,nx->n", positive.sum(axis=1, dtype=np.float64), ox * ox) / total
    myy = np.einsum("ny,ny->n", positive.sum(axis=2, dtype=np.float64), oy * oy) / total
    mxy = np.einsum("nyx,nx,ny->n", positive.astype(np.float64), ox, oy, optimize=True) / total
    half_trace, det = (mxx + myy) / 2, mxx * myy - mxy**2
    root = np.sqrt(np.maximum(half_trace**2 - det, 0))
    return np.sqrt((half_trace + root) / np.maximum(half_trace - root, 1e-12))


FIELD_CELLS = 6  # the frame split FIELD_CELLS x FIELD_CELLS: a spot's typical area is its cell's


def _typical_area(
    seeds: NDArray[np.float64], area: NDArray, big_enough: NDArray[np.bool_], shape: tuple
) -> NDArray[np.float64]:
    """Each component's typical area: the median area of the big-enough components in its
    cell of the frame, so that a lens's wider spots at the field edge are not taken for merged
    ones (in a sparse pattern a cell holds a spot or two: its own area, never "merged" by area,
    as spots that far apart cannot merge); the frame's median in a cell with none."""
    height, width = shape
    row = np.minimum(seeds[:, 1] * FIELD_CELLS // height, FIELD_CELLS - 1).astype(np.intp)
    column = np.minimum(seeds[:, 0] * FIELD_CELLS // width, FIELD_CELLS - 1).astype(np.intp)
    cell = row * FIELD_CELLS + column
    chosen = np.flatnonzero(big_enough)
    typical = np.full(FIELD_CELLS * FIELD_CELLS, float(np.median(area[chosen])))
    cells, sizes = cell[chosen], area[chosen].astype(np.float64)
    order = np.lexsort((sizes, cells))
    cells, sizes = cells[order], sizes[order]
    found, start, count = np.unique(cells, return_index=True, return_counts=True)
    typical[found] = (sizes[start + (count - 1) // 2] + sizes[start + count // 2]) / 2.0
    return typical[cell]


def detect_spots(
    image: NDArray,
    k_sigma: float = 6.0,
    min_area_px: int = 3,
    saturation_dn: float | None = None,
    window_radius_px: int | None = None,
    max_elongation: float = 1.3,
    max_area_factor: float = 3.0,
    background_cell_px: int = 64,
) -> Spots:
    """Detect and centroid the spots of a dark-background point-pattern frame.

    `saturation_dn` (e.g. 2**bit_depth - 1) rejects spots whose brightest pixel reaches it;
    `window_radius_px` defaults to the component size plus a margin.
    """
    image = np.asarray(image)
    if image.ndim != 2 or image.size == 0:
        raise RetinaError(f"spot detection needs a 2-D grey frame, got shape {image.shape}")
    if k_sigma <= 0:
        raise RetinaError(f"k_sigma must be positive, got {k_sigma}")
    background = background_map(
        image, background_cell_px, _BUFFERS.get("background", image.shape, np.float32)
    )
    # The residual (image - background, in float32) is never held whole: the noise comes from a
    # strided sample of it, the threshold is applied a band of rows at a time and the windows
    # are cut from the image and the background. The same float32 values, less memory traffic.
    strided = np.s_[::NOISE_STRIDE, ::NOISE_STRIDE]
    sigma = max(_mad_sigma(_residual(image[strided], background[strided]).ravel()), 1e-6)
    mask = _above(image, background, k_sigma * sigma).view(np.uint8)
    area, extent, seeds = _components(mask)
    big_enough = area >= min_area_px
    if window_radius_px is None:
        typical = np.percentile(extent[big_enough], 90) if big_enough.any() else 3
        window_radius_px = int(np.ceil(typical / 2)) + 2
    radius = int(window_radius_px)
    height, width = image.shape
    reasons = np.full(len(area), "", dtype="<U9")
    reasons[~big_enough] = "small"
    if big_enough.any():
        typical_area = _typical_area(seeds, area, big_enough, image.shape)
        reasons[(reasons == "") & (area > max_area_factor * typical_area)] = "merged"
    centres = np.rint(seeds).astype(np.int64)
    inside = (
        (centres[:, 0] - radius >= 0)
        & (centres[:, 1] - radius >= 0)
        & (centres[:, 0] + radius < width)
        & (centres[:, 1] + radius < height)
    )
    reasons[(reasons == "") & ~inside] = "edge"
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    live = np.flatnonzero(reasons == "")
    xy = seeds.astype(np.float64).copy()
    flux = np.zeros(len(area))
    elongation = np.ones(len(area))
    for final in (False, True):  # centroid, re-centre the window on it, centroid again
        patch = _residual(
            windows(image, centres[live], radius), windows(background, centres[live], radius)
        )
        flux[live], dx, dy = _centroid(patch, offsets)
        if final:  # the shape of the re-centred window decides
            elongation[live] = _elongation(patch, dx, dy, offsets)
        xy[live] = centres[live] + np.column_stack([dx, dy])
        new_centres = np.rint(xy[live]).astype(np.int64)
        still_inside = np.all(
            (new_centres - radius >= 0) & (new_centres + radius < [width, height]), axis=1
        )
        reasons[live[~still_inside]] = "edge"
        centres[live[still_inside]] = new_centres[still_inside]
        live = live[still_inside]
    reasons[live[elongation[live] > max_elongation]] = "merged"
    reasons[live[flux[live] <= 0]] = "small"
    live = np.flatnonzero(reasons == "")
    # the brightest raw pixel (as float32: the max commutes with the monotone cast)
    peak = windows(image, centres[live], radius).max(axis=(1, 2)).astype(np.float32)
    if saturation_dn is not None:
        reasons[live[peak >= saturation_dn]] = "saturated"
    keep = reasons[live] == ""
    accepted = live[keep]
    rejected = np.flatnonzero(reasons != "")
    return Spots(
        xy_px=xy[accepted],
        flux_dn=flux[accepted],
        peak_dn=peak[keep].astype(np.float64),
        area_px=area[accepted],
        snr=flux[accepted] / (sigma * (2 * radius + 1)),
        background_dn=float(fast_median(background.ravel(), overwrite_input=True)),  # last use
        noise_dn=sigma,
        rejected_xy_px=xy[rejected],
        rejected_reason=reasons[rejected],
    )
