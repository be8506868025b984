"""The panel's per-pixel emission measured through the camera (issue 15, item 2).

Single lit pixels on a grid of pitch p screen px, stepped through the p x p offsets, light every
pixel of the region once; p follows from the measured spot size, so that the box apertures
(placed where the calibration's D images each pixel) of one pattern never overlap. Fluxes are
box sums of the dark-subtracted frame read off its integral image. A pixel's relative emission
is its flux over the smooth local flux (a Gaussian-weighted mean of its neighbours'), which
takes out vignetting, the optics' transmission and the aperture's share of the spot; each
pattern's level is first matched to its neighbours' (a source that drifts between patterns).
Where the noise (photon transfer of one pattern grabbed twice) is large against the panel's
spread (faint, vignetted pixels) a value shrinks towards 1 in proportion (a Wiener estimate);
pixels whose aperture leaves the frame stay 1, with the panel's spread as their sigma.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter, median

from hardware.base import Bench, Camera, DisplayCurve, OperationCancelledError
from retina_gui.core.calibration.acquisition import Progress, auto_expose, show_and_grab
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import ScreenRegion, pattern_frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.radiometry.emission import EmissionMap
from retina_gui.core.radiometry.photometry import (
    box_sums,
    boxes_inside,
    camera_px,
    integral_image,
    seen_region,
)

PROBE_HALF_PX = 12  # box half-width (camera px) in which the probe's spot sizes are measured
SPOT_PERCENTILE = 95.0  # the spot size the apertures are made for: nearly the widest
LEVEL_PIXELS = 1000  # pixels per pattern from which its level is matched (3 % / 31: 0.1 %)
MAX_PITCH_PX = 64  # 4096 patterns: a spot wider than this allows is a bench out of focus
SPARSE_LEVELS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)  # of DN max: the single-pixel response's DN


@dataclass(frozen=True)
class EmissionSettings:
    """How the map is measured: the screen region (None: all the camera sees), the aperture's
    half-width in spot sigmas, the smoothing scale of the local flux (screen px), the probe
    grid's pitch (screen px) and the dark frames averaged."""

    region: ScreenRegion | None = None
    box_sigmas: float = 3.0
    smooth_px: float = 6.0
    probe_step_px: int = 48
    dark_frames: int = 2


@dataclass(frozen=True)
class EmissionMeasurement:
    """The map, the exposure it was taken at and what it took."""

    emission: EmissionMap
    exposure_us: float
    statistics: dict = field(default_factory=dict)


class _Crop:
    """The camera window holding every aperture of the region (frames are cut to it)."""

    def __init__(self, centres: NDArray, reach: int, width: int, height: int) -> None:
        low = np.maximum(np.floor(centres.min(axis=0)) - reach, 0).astype(int)
        high = np.minimum(np.ceil(centres.max(axis=0)) + reach + 1, [width, height]).astype(int)
        self.x0, self.y0 = low
        self.width, self.height = high - low
        self.centres = centres - low  # in the window

    def cut(self, data: NDArray) -> NDArray[np.float32]:
        window = data[self.y0 : self.y0 + self.height, self.x0 : self.x0 + self.width]
        return window.astype(np.float32)


def spot_sigma(image: NDArray, centres: NDArray) -> NDArray[np.float64]:
    """RMS radius (camera px, mean of both axes) of the spots at these centres: second moments
    in boxes summed off integral images of I, I x, I x^2, I y, I y^2."""
    height, width = image.shape
    centres = centres[boxes_inside(centres, PROBE_HALF_PX, width, height)]
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    light = np.clip(image, 0.0, None).astype(np.float64)
    total, sx, sxx, sy, syy = (
        box_sums(integral_image(light * weight), centres, PROBE_HALF_PX)
        for weight in (1.0, x, x * x, y, y * y)
    )
    lit = total > 0
    var_x = sxx[lit] / total[lit] - (sx[lit] / total[lit]) ** 2
    var_y = syy[lit] / total[lit] - (sy[lit] / total[lit]) ** 2
    return np.sqrt(np.clip((var_x + var_y) / 2.0, 0.0, None))


def _pitch(grid_camera: NDArray, half: int) -> int:
    """Screen pitch keeping boxes of `half` apart: the camera's smallest Chebyshev step per
    screen pixel (across the region's grid, both axes) into 2 half + 2 camera px."""
    step_x = np.abs(np.diff(grid_camera, axis=1)).max(axis=-1).min()
    step_y = np.abs(np.diff(grid_camera, axis=0)).max(axis=-1).min()
    pitch = int(np.ceil((2 * half + 2) / min(step_x, step_y)))
    if pitch > MAX_PITCH_PX:
        raise RetinaError(
            f"the spots are {half} camera px wide: {pitch}^2 patterns would be needed; bring "
            "the bench into focus (stage positions) or lower EmissionSettings.box_sigmas"
        )
    return pitch


def _smooth(values: NDArray, valid: NDArray, sigma_px: float) -> NDArray[np.float64]:
    """Gaussian-weighted mean of the valid values around each pixel (normalised convolution)."""
    weight = valid.astype(np.float64)
    total = gaussian_filter(np.where(valid, values, 0.0), sigma_px, mode="constant")
    norm = gaussian_filter(weight, sigma_px, mode="constant")
    return np.divide(total, norm, out=np.ones_like(total), where=norm > 1e-6)


@dataclass(frozen=True)
class _Layout:
    """The region's pixels (screen px, row by row), their apertures' centres in the camera window,
    the pattern each belongs to and the aperture's half-width."""

    screen_xy: NDArray[np.float64]
    centres: NDArray[np.float64]
    pattern: NDArray[np.int64]
    inside: NDArray[np.bool_]
    half: int


def _acquire(
    layout: _Layout,
    grab: Callable[[NDArray], NDArray[np.float32]],
    frame_of: Callable[[NDArray], NDArray],
    dark: NDArray[np.float32],
    progress: Progress | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Box fluxes (DN) of every pixel, one pattern per grab (NaN where the box leaves the
    window), and the first pattern's fluxes grabbed again (for the photon transfer)."""
    count = int(layout.pattern.max()) + 1
    order = np.argsort(layout.pattern, kind="stable")
    bounds = np.searchsorted(layout.pattern[order], np.arange(count + 1))
    flux = np.full(len(layout.screen_xy), np.nan)
    again = np.full(len(layout.screen_xy), np.nan)
    started = time.monotonic()
    for n in range(count):
        members = order[bounds[n] : bounds[n + 1]]
        image = frame_of(layout.screen_xy[members])
        measured = members[layout.inside[members]]
        for target in (flux, again) if n == 0 else (flux,):
            table = integral_image(grab(image) - dark)
            target[measured] = box_sums(table, layout.centres[measured], layout.half)
        if progress is not None:
            left = (time.monotonic() - started) / (n + 1) * (count - n - 1)
            progress(n + 1, count, f"emission pattern {n + 1} of {count}, about {left:.0f} s left")
    return flux, again


def _relative(
    flux: NDArray, pattern: NDArray, shape: tuple[int, int], smooth_px: float
) -> NDArray[np.float64]:
    """Flux over the smooth local flux, each pattern's level matched to its neighbours' first."""
    valid = np.isfinite(flux)
    count = int(pattern.max()) + 1
    # a pattern's level, from the median of its pixels' ratios, is only worth matching when the
    # panel's spread averages out over them
    matched = np.bincount(pattern[valid], minlength=count).min() >= LEVEL_PIXELS
    for _ in range(2 if matched else 0):
        local = _smooth(flux.reshape(shape), valid.reshape(shape), smooth_px).ravel()
        labels = np.where(valid, pattern + 1, 0)
        levels = np.asarray(median(flux / local, labels, np.arange(1, count + 1)))
        flux = flux / np.where(np.isfinite(levels), levels, 1.0)[pattern]
    local = _smooth(flux.reshape(shape), valid.reshape(shape), smooth_px).ravel()
    return np.where(valid, flux / local, np.nan)


def _wiener(
    ratio: NDArray, flux: NDArray, again: NDArray, read_var: float
) -> tuple[NDArray[np.float32], NDArray[np.float32], dict]:
    """Values shrunk towards 1 by their noise against the panel's spread, and their sigma.

    Noise variance of a flux F (DN^2): read_var + gain F, the gain from the pattern grabbed twice
    (half the variance of the difference, less the read part, per DN of flux)."""
    valid = np.isfinite(ratio)
    twice = valid & np.isfinite(again)
    diff = flux[twice] - again[twice]
    gain = max(float((np.mean(diff**2) / 2 - read_var) / np.mean(flux[twice])), 0.0)
    noise = np.full(ratio.shape, np.inf)
    noise[valid] = np.sqrt(read_var + gain * np.clip(flux[valid], 0, None)) / flux[valid]
    well = valid & (noise < np.median(noise[valid]) * 2)
    spread_var = max(float(np.var(ratio[well]) - np.mean(noise[well] ** 2)), 0.0)
    keep = np.zeros(ratio.shape)
    keep[valid] = spread_var / (spread_var + noise[valid] ** 2)
    values = np.where(valid, 1.0 + (np.nan_to_num(ratio, nan=1.0) - 1.0) * keep, 1.0)
    sigma = np.where(valid, noise * np.sqrt(keep), np.sqrt(spread_var))
    figures = {
        "emission_rms": float(np.sqrt(spread_var)),
        "noise_rms": float(np.sqrt(np.mean(noise[valid] ** 2))),
        "camera_gain_dn_per_e": gain,
        "measured_pixels": int(valid.sum()),
        "unmeasured_pixels": int((~valid).sum()),
        "shrunk_pixels": int(np.sum(valid & (keep < 0.5))),
    }
    return values.astype(np.float32), sigma.astype(np.float32), figures


def _sparse_response(
    camera: Camera,
    grab: Callable[[NDArray], NDArray[np.float32]],
    frame_at: Callable[[int], NDArray],
    centres: NDArray,
    curve: DisplayCurve,
    exposure_us: float,
) -> dict:
    """Single pixels' flux at a few DN relative to DN max's (the probe grid, each DN exposed
    longer by the power of two that `curve` says it is fainter), and its largest departure from
    `curve` (the flat patch's response): whether a lone pixel follows the same curve."""
    high = camera.exposure_range_us[1]
    dn_max = curve.dn_max
    levels = [max(1, round(dn_max * f)) for f in SPARSE_LEVELS]
    rates = {}
    for dn in levels:
        exposure = min(exposure_us * 2.0 ** np.floor(-np.log2(curve.radiance(dn))), high)
        camera.set_exposure(float(exposure))
        dark = grab(frame_at(0))
        flux = box_sums(integral_image(grab(frame_at(dn)) - dark), centres, PROBE_HALF_PX)
        rates[dn] = flux / camera.exposure_us
    ratio = {dn: float(np.median(rates[dn] / rates[dn_max])) for dn in levels}
    deviation = max(abs(ratio[dn] / float(curve.radiance(dn)) - 1.0) for dn in levels)
    return {"relative_flux": {str(dn): r for dn, r in ratio.items()}, "max_deviation": deviation}


def measure_emission(
    bench: Bench,
    calibration: Calibration,
    settings: EmissionSettings | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    response: DisplayCurve | None = None,
) -> EmissionMeasurement:
    """Measure the relative emission of every pixel of the region; with the flat `response`,
    also the single-pixel response against it. The camera's exposure and the display are put
    back after. OperationCancelledError when `cancel` is set."""
    settings = settings or EmissionSettings()
    display, camera = bench.display, bench.camera
    level, dtype = (1 << display.bit_depth) - 1, display.current_frame().dtype
    exposure_before, shown_before = camera.exposure_us, display.current_frame().copy()
    started = time.monotonic()
    region = settings.region or seen_region(calibration, margin_px=PROBE_HALF_PX)
    cols = np.arange(int(np.ceil(region.x0)), int(np.floor(region.x1)) + 1)
    rows = np.arange(int(np.ceil(region.y0)), int(np.floor(region.y1)) + 1)
    if len(cols) < 2 or len(rows) < 2:
        raise RetinaError("the emission map's region must span at least 2 x 2 screen pixels")
    xs, ys = np.meshgrid(cols - cols[0], rows - rows[0])
    screen_xy = np.column_stack([xs.ravel() + cols[0], ys.ravel() + rows[0]]).astype(float)
    grid_camera = camera_px(calibration, screen_xy).reshape(len(rows), len(cols), 2)
    crop = _Crop(grid_camera.reshape(-1, 2), 2 * PROBE_HALF_PX, camera.width, camera.height)

    def frame_of(pixels: NDArray, dn: int = level) -> NDArray:
        return pattern_frame(pixels, display.width, display.height, dn, dtype)

    def grab(image: NDArray) -> NDArray[np.float32]:
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError("emission map cancelled; run it again")
        return crop.cut(show_and_grab(bench, image).data)

    try:
        step = settings.probe_step_px
        on_probe = ((xs % step == 0) & (ys % step == 0)).ravel()
        probe = frame_of(screen_xy[on_probe])
        exposure = auto_expose(bench, probe)
        darks = [grab(np.zeros_like(probe)) for _ in range(max(settings.dark_frames, 2))]
        dark = np.mean(darks, axis=0, dtype=np.float32)
        dark_noise = float(np.std(darks[1] - darks[0]) / np.sqrt(2))
        on_probe &= boxes_inside(crop.centres, PROBE_HALF_PX, crop.width, crop.height)
        probe_centres = crop.centres[on_probe]
        if len(probe_centres) == 0:
            raise RetinaError("no probe spot of the emission map lies inside the camera frame")
        sigma = spot_sigma(grab(probe) - dark, probe_centres)
        sparse = None
        if response is not None:

            def probe_at(dn: int) -> NDArray:
                return frame_of(screen_xy[on_probe], dn)

            sparse = _sparse_response(camera, grab, probe_at, probe_centres, response, exposure)
            camera.set_exposure(exposure)
        spot_px = float(np.percentile(sigma, SPOT_PERCENTILE))
        half = int(np.ceil(settings.box_sigmas * spot_px))
        pitch = _pitch(grid_camera, half)
        pattern = ((ys % pitch) * pitch + xs % pitch).ravel()
        inside = boxes_inside(crop.centres, half, crop.width, crop.height)
        layout = _Layout(screen_xy, crop.centres, pattern, inside, half)
        flux, again = _acquire(layout, grab, frame_of, dark, progress)
    finally:
        camera.set_exposure(exposure_before)
        display.show(shown_before)
    ratio = _relative(flux, pattern, xs.shape, settings.smooth_px)
    read_var = (2 * half + 1) ** 2 * dark_noise**2
    values, sigma_map, figures = _wiener(ratio, flux, again, read_var)
    shape = xs.shape
    emission = EmissionMap(
        int(cols[0]), int(rows[0]), values.reshape(shape), sigma_map.reshape(shape)
    )
    statistics = {
        **figures,
        "patterns": pitch * pitch,
        "pitch_px": pitch,
        "spot_sigma_camera_px": spot_px,
        "aperture_camera_px": 2 * half + 1,
        "region_px": [int(cols[0]), int(rows[0]), len(cols), len(rows)],
        "seconds": round(time.monotonic() - started, 2),
    }
    if sparse is not None:
        statistics["sparse_response"] = sparse
    return EmissionMeasurement(emission, exposure, statistics)
