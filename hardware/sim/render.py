"""The twin's camera image: dense (remap + blur) and sparse (exact per-pixel PSF) rendering, sensor.

Dense path: the whole display frame (radiance) is warped with cv2.remap maps camera pixel -> screen
pixel, scaled by each camera pixel's area on the screen and by vignetting, blurred with the
field-dependent spot (two Gaussian blurs blended by field), then turned into electrons and DN; the
frame's LoS jitter moves the maps by its screen equivalent. Building the maps takes 0.3-0.6 s, so
while a stage moves the twin renders with the newest exact maps moved to the current state to
first order (moved_maps: 0.03 screen px at most after a 3 mm move) and builds the exact maps of
the settled state on a background thread (SimTwin).
Sparse path (few lit pixels): every lit screen pixel is rendered exactly as its box footprint
(the pixel's square mapped into the camera) convolved with the local Gaussian spot, integrated
over each camera pixel in closed form, so its centroid is where the truth map says (plus the
frame's jitter, which the caller draws).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.interpolate import RectBivariateSpline
from scipy.special import ndtr

from hardware.presets import SensorNoise
from hardware.sim.facility import FacilityModel

SQRT_2PI = np.sqrt(2.0 * np.pi)
SPARSE_CHUNK = 1 << 18  # footprint pixels summed per np.add.at (bounds their arrays: 4 MB)
WEIGHED_TOGETHER = 4096  # spots whose axis weights are computed in one go (bounds memory)
SPARSE_REACH_SIGMA = 4.5  # window half-width in spot sigmas (beyond it: < 1e-5 of the light)
# the render windows' half-widths (px), each about a fifth wider than the last: few batches
WINDOW_REACHES = np.unique(np.ceil(1.2 ** np.arange(60))).astype(np.int64)
MAP_STEP_PX = 8  # spacing of the exactly inverted nodes of the dense maps
NOISE_POOL = 1 << 23  # standard normal samples drawn once per camera, read at random offsets


@dataclass
class DenseMaps:
    """Precomputed remap maps of one facility state (camera-sized float32 arrays)."""

    map_x: np.ndarray
    map_y: np.ndarray
    area: np.ndarray  # screen pixels seen by each camera pixel
    weight_high: np.ndarray  # blend weight of the wider blur
    sigma_low_px: float
    sigma_high_px: float
    screen_per_camera_px: np.ndarray  # (2, 2) mean d(screen x, y) / d(camera x, y)


def dense_maps(model: FacilityModel) -> DenseMaps:
    """Camera pixel -> screen pixel maps: the exact inverse on a coarse grid, cubic in between."""
    cam = model.camera
    step = MAP_STEP_PX
    cols = np.arange(0, cam.width + step, step, dtype=np.float64)
    rows = np.arange(0, cam.height + step, step, dtype=np.float64)
    grid_c, grid_r = np.meshgrid(cols, rows)
    coarse_cam = np.column_stack([grid_c.ravel(), grid_r.ravel()])
    coarse_screen = model.camera_to_screen(coarse_cam)
    coarse = coarse_screen.reshape(len(rows), len(cols), 2)
    fine_r, fine_c = np.arange(cam.height), np.arange(cam.width)
    map_x, map_y = (
        RectBivariateSpline(rows, cols, coarse[..., axis])(fine_r, fine_c).astype(np.float32)
        for axis in (0, 1)
    )
    dxdr, dxdc = np.gradient(map_x)
    dydr, dydc = np.gradient(map_y)
    area = np.abs(dxdc * dydr - dxdr * dydc)
    # vignetting: the share of the pupil each seen screen point fills, smooth over the field
    transmission = model.transmission(coarse_screen).reshape(len(rows), len(cols))
    if np.any(transmission < 1.0):
        area *= RectBivariateSpline(rows, cols, transmission, kx=1, ky=1)(fine_r, fine_c)
    area = area.astype(np.float32)
    # field-dependent spot: sigma at every coarse node from the screen point it sees
    sigma = model.spot_sigma_px(coarse_screen, coarse_cam).reshape(len(rows), len(cols))
    low, high = float(sigma.min()), float(sigma.max())
    weight = (sigma - low) / max(high - low, 1e-9)
    weight_full = RectBivariateSpline(rows, cols, weight, kx=1, ky=1)(fine_r, fine_c)
    weight_full = weight_full.astype(np.float32)
    slope = np.array([[dxdc.mean(), dxdr.mean()], [dydc.mean(), dydr.mean()]])
    return DenseMaps(map_x, map_y, area, weight_full, low, high, slope)


MOVED_RESIDUAL_PX = 0.01  # screen px of the moved maps' non-affine part worth adding


def moved_maps(maps: DenseMaps, model: FacilityModel, nodes: int = 9) -> DenseMaps:
    """Maps of another state to first order: the affine change of the screen point each camera
    pixel sees, fitted at nodes x nodes exact inversions of `model` and applied to `maps`
    (the magnification and shift of a moving stage; blur and vignetting stay as they were)."""
    height, width = maps.map_x.shape
    rows = np.linspace(0, (height - 1) // MAP_STEP_PX, nodes).round().astype(int) * MAP_STEP_PX
    cols = np.linspace(0, (width - 1) // MAP_STEP_PX, nodes).round().astype(int) * MAP_STEP_PX
    grid_r, grid_c = (axis.ravel() for axis in np.meshgrid(rows, cols, indexing="ij"))
    ones = np.ones(len(grid_r))
    old = np.column_stack([maps.map_x[grid_r, grid_c], maps.map_y[grid_r, grid_c], ones])
    new = model.camera_to_screen(np.column_stack([grid_c, grid_r]).astype(np.float64))
    coef = np.linalg.lstsq(old, new, rcond=None)[0]  # new = [x, y, 1] @ coef
    linear = coef[:2].T  # d(new screen) / d(old screen)
    map_x, map_y = (
        cv2.addWeighted(maps.map_x, coef[0, k], maps.map_y, coef[1, k], coef[2, k]) for k in (0, 1)
    )
    # what the affine change leaves (a traced lens's distortion follows the move too), cubic
    # between the nodes; nothing to add for thin lenses
    left = (new - old @ coef).reshape(nodes, nodes, 2)
    if np.abs(left).max() > MOVED_RESIDUAL_PX:
        # on a grid an eighth as fine, placed where cv2.resize's bilinear samples it from
        shape = -(-height // MAP_STEP_PX), -(-width // MAP_STEP_PX)
        at = [
            (np.arange(n) + 0.5) * (size / n) - 0.5
            for n, size in zip(shape, (height, width), strict=True)
        ]
        for target, k in ((map_x, 0), (map_y, 1)):
            coarse = RectBivariateSpline(rows, cols, left[..., k])(*at).astype(np.float32)
            cv2.add(target, cv2.resize(coarse, (width, height)), target)
    area = maps.area * np.float32(abs(np.linalg.det(linear)))
    return DenseMaps(
        map_x, map_y, area, maps.weight_high, maps.sigma_low_px, maps.sigma_high_px,
        linear @ maps.screen_per_camera_px,
    )  # fmt: skip


def render_dense(
    radiance: np.ndarray, maps: DenseMaps, shift_px: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """Photo-electron rate image (e-/us) of a whole radiance frame (e-/us per screen pixel),
    moved by shift_px (x, y) camera px (the frame's LoS jitter)."""
    map_x, map_y = maps.map_x, maps.map_y
    if any(shift_px):  # the image at c - shift: maps at c less their mean slope times shift
        dx, dy = maps.screen_per_camera_px @ np.asarray(shift_px, dtype=np.float64)
        map_x, map_y = cv2.subtract(map_x, float(dx)), cv2.subtract(map_y, float(dy))
    warped = cv2.remap(radiance, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    cv2.multiply(warped, maps.area, warped)
    low = cv2.GaussianBlur(warped, (0, 0), maps.sigma_low_px)
    extra = np.sqrt(maps.sigma_high_px**2 - maps.sigma_low_px**2)
    if extra < 0.3:
        return low
    # the wider spot: the extra blur at half resolution (the 2x2 average and the bilinear
    # return add about 0.9 px^2 of variance, taken off), blended in by field
    height, width = low.shape
    half = cv2.resize(low, (width // 2, height // 2), interpolation=cv2.INTER_AREA)
    sigma_half = np.sqrt(max(extra**2 - 0.9, 0.25)) / 2.0
    high = cv2.resize(cv2.GaussianBlur(half, (0, 0), sigma_half), (width, height))
    cv2.subtract(high, low, high)
    cv2.multiply(high, maps.weight_high, high)
    return cv2.add(high, low, high)


def box_gaussian_cdf(x: np.ndarray, width: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """CDF of a unit box of the given width convolved with a Gaussian (closed form)."""

    def psi(t: np.ndarray) -> np.ndarray:  # antiderivative of the normal CDF
        return t * ndtr(t) + np.exp(-0.5 * t * t) / SQRT_2PI

    half = width / 2.0
    return sigma / width * (psi((x + half) / sigma) - psi((x - half) / sigma))


def pixel_stencil(model: FacilityModel, xy_screen_px: np.ndarray) -> np.ndarray:
    """Where each screen pixel's centre and the midpoints of its four edges (+x, -x, +y, -y)
    land in the camera, (N, 5, 2): its spot's centre and footprint in `render_sparse`."""
    offsets = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
    stencil = (xy_screen_px[:, None, :] + offsets[None]).reshape(-1, 2)
    return model.screen_to_camera(stencil).reshape(len(xy_screen_px), 5, 2)


def render_sparse(
    model: FacilityModel,
    xy_screen_px: np.ndarray,
    rate_e_per_us: np.ndarray,
    shift_px: np.ndarray | None = None,
    stencil: np.ndarray | None = None,
    canvas: SparseCanvas | None = None,
) -> np.ndarray:
    """Photo-electron rate image (e-/us) of isolated lit screen pixels, each rendered exactly,
    its spot moved by shift_px ((2,) or (N, 2) camera px: the frame's LoS jitter) when given;
    `stencil` is their `pixel_stencil` (computed when not given). Rendered in `canvas` when
    given: the image returned is its own, valid until its next render."""
    cam = model.camera
    n = len(xy_screen_px)
    mapped = pixel_stencil(model, xy_screen_px) if stencil is None else stencil
    centre = mapped[:, 0] if shift_px is None else mapped[:, 0] + shift_px
    edge_u = mapped[:, 1] - mapped[:, 2]  # the pixel's edge vectors in the camera
    edge_v = mapped[:, 3] - mapped[:, 4]
    # per camera axis, a box with the second moment of the pixel's parallelogram footprint
    width = np.sqrt(edge_u**2 + edge_v**2)
    sigma = model.spot_sigma_px(xy_screen_px, centre)
    rate = rate_e_per_us * model.transmission(xy_screen_px)
    # each spot in a window about as large as it needs, spots of one window size together
    need = np.ceil(width.max(axis=1) / 2.0 + SPARSE_REACH_SIGMA * sigma) + 1
    reach = WINDOW_REACHES[np.searchsorted(WINDOW_REACHES, need)]
    order = np.argsort(reach, kind="stable")
    size = (cam.width, cam.height)
    canvas = SparseCanvas(size) if canvas is None else canvas
    canvas.sums.fill(0.0)
    for first in range(0, n, WEIGHED_TOGETHER):
        chunk = order[first : first + WEIGHED_TOGETHER]
        # the chunk's axis weights at its widest window, in one set of array operations (each
        # hands the GIL over: per window size, they cost more than they compute), each spot's
        # cut to its own window
        widest = int(reach[chunk[-1]])
        grid, weight = _axis_weights(size, centre[chunk], width[chunk], sigma[chunk], widest)
        for batch, k in _batches(reach[chunk]):
            window = slice(widest - k, widest + k + 1)
            room = canvas.room((batch.stop - batch.start) * (2 * k + 1) ** 2)
            spot_grid, spot_weight = grid[:, batch, window], weight[:, batch, window]
            _footprints(size, spot_grid, spot_weight, rate[chunk[batch]], *room)
            np.add.at(canvas.sums, *room)  # each pixel's values in spot order, from 0
    np.copyto(canvas.image, canvas.sums.reshape(canvas.image.shape), casting="same_kind")
    return canvas.image


def _batches(reach: np.ndarray) -> Iterator[tuple[slice, int]]:
    """Runs of spots of one window half-width in `reach` (sorted), each cut into batches whose
    footprints fit SPARSE_CHUNK pixels: (the batch, its half-width)."""
    ends = np.flatnonzero(np.diff(reach)) + 1
    for low, high in zip([0, *ends], [*ends, len(reach)], strict=True):
        k = int(reach[low])
        per_batch = max(1, SPARSE_CHUNK // (2 * k + 1) ** 2)
        for start in range(low, high, per_batch):
            yield slice(start, min(start + per_batch, high)), k


class SparseCanvas:
    """What `render_sparse` renders in, reused frame after frame (one render at a time): the
    float64 sums of the footprints over the sensor, the float32 image they end in, and room for a
    chunk of footprint pixels (flat indices and values)."""

    def __init__(self, size: tuple[int, int]) -> None:
        self.sums = np.zeros(size[0] * size[1])
        self.image = np.empty((size[1], size[0]), np.float32)
        self._flat, self._values = np.empty(0, np.int64), np.empty(0)

    def room(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """(flat indices, values) arrays of `count` footprint pixels to write into."""
        if count > len(self._flat):
            length = max(count, min(SPARSE_CHUNK, 2 * count))
            self._flat, self._values = np.empty(length, np.int64), np.empty(length)
        return self._flat[:count], self._values[:count]


def _axis_weights(
    size: tuple[int, int],
    centre: np.ndarray,
    width: np.ndarray,
    sigma: np.ndarray,
    reach: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Per camera axis (columns, then rows: the first index), each spot's 2 reach + 1 pixel
    indices (clipped to the sensor) and its box (x) Gaussian light on them (0 beyond the
    sensor's edge): two (2, n, 2 reach + 1) arrays."""
    base = np.rint(centre).astype(np.int64).T[:, :, None]
    grid = base + np.arange(-reach, reach + 1)
    rel_edges = (base - centre.T[:, :, None]) + (np.arange(-reach, reach + 2) - 0.5)
    weight = np.diff(box_gaussian_cdf(rel_edges, width.T[:, :, None], sigma[:, None]), axis=2)
    limit = np.array(size)[:, None, None]
    weight[(grid < 0) | (grid >= limit)] = 0.0  # spots cut by the sensor edge lose that light
    return np.clip(grid, 0, limit - 1), weight


def _footprints(
    size: tuple[int, int],
    grid: np.ndarray,
    weight: np.ndarray,
    rate: np.ndarray,
    flat: np.ndarray,
    values: np.ndarray,
) -> None:
    """Write the flat pixel indices and values of box (x) Gaussian spots integrated over camera
    pixels, from their `_axis_weights` (2, n, k), into `flat` and `values` (n k^2 each, spot by
    spot)."""
    (col, row), (w_col, w_row) = grid, weight
    side = w_col.shape[1]
    shape = (len(rate), side, side)
    np.multiply((rate[:, None] * w_row)[:, :, None], w_col[:, None, :], out=values.reshape(shape))
    np.add((row * size[0])[:, :, None], col[:, None, :], out=flat.reshape(shape))


class SensorModel:
    """Shot + read noise, full well, gain, dark level and ADC of one camera.

    Noise is Gaussian with variance e + read^2 (shot noise in the Gaussian limit); its samples come
    from a pool drawn once from the seed and read at an offset drawn from the frame's own generator,
    which keeps each frame a function of the seed and that frame alone, independent pixel by pixel,
    at a fraction of the cost.
    """

    def __init__(
        self, noise: SensorNoise, bit_depth: int, pool_seed: np.random.SeedSequence
    ) -> None:
        self.noise, self.bit_depth, self._pool_seed = noise, bit_depth, pool_seed
        self._pool: np.ndarray | None = None
        self._noisy: np.ndarray | None = None  # reused from frame to frame (one at a time)

    def _normal(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        size = shape[0] * shape[1]
        if self._pool is None or len(self._pool) < 2 * size:
            pool = np.random.default_rng(self._pool_seed)
            self._pool = pool.standard_normal(max(NOISE_POOL, 2 * size), dtype=np.float32)
        start = int(rng.integers(0, len(self._pool) - size))
        return self._pool[start : start + size].reshape(shape)

    def readout(
        self, electrons: np.ndarray, gain_db: float, rng: np.random.Generator
    ) -> np.ndarray:
        """DN image (uint16, or uint8 for 8-bit sensors) of a photo-electron image; this frame's
        random draws come from rng. Not thread-safe: the caller renders one frame at a time."""
        noise = self.noise
        if self._noisy is None or self._noisy.shape != electrons.shape:
            self._noisy = np.empty(electrons.shape, np.float32)
        noisy = cv2.add(electrons, noise.read_noise_e**2, self._noisy)
        cv2.sqrt(noisy, noisy)
        cv2.multiply(noisy, self._normal(electrons.shape, rng), noisy)
        cv2.add(noisy, electrons, noisy)
        cv2.min(noisy, noise.full_well_e, noisy)
        gain = noise.conversion_gain_dn_per_e * 10.0 ** (gain_db / 20.0)
        depth = cv2.CV_16U if self.bit_depth > 8 else cv2.CV_8U
        # rounds to the nearest DN and saturates at 0, as an ADC does
        dn = cv2.addWeighted(noisy, gain, noisy, 0.0, noise.dark_level_dn, dtype=depth)
        return cv2.min(dn, (1 << self.bit_depth) - 1, dn)
