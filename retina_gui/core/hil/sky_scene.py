"""The real sky on the display (paper section 6.1): stars given as camera-frame lines of sight, at
the flux their magnitudes give at the camera, compensated upstream and converted to display DN.

magnitude -> e-/s at the camera (zero point, Pogson) -> relative display flux (the e-/us one
display pixel at full scale gives at the camera, measured through the camera) -> LoS -> screen
pixel through K_s -> D^-1 (upstream compensation) -> three-pixel split (or the nearest pixel) ->
DN through the display's curve. Each star is shown or not, and why not, by its index, so the
truth stays aligned with the catalogue.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import Bench, RadiometricCurve
from retina_gui.core.calibration.acquisition import auto_expose, show_and_grab, spots_for
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import project_distorted
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.compensation.subpixel import PixelSplit, three_pixel_split
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.stars import POINT_MODES, PointMode
from retina_gui.core.imaging.radiometry import display_frame

# photons/s/cm^2 of a V = 0 star over the V band (Bessell 1998: 3.63e-9 erg/s/cm^2/A at 5500 A,
# 880 A wide): the default zero point's source, times the pupil area and the quantum efficiency
V0_PHOTONS_PER_S_CM2 = 8.85e5
DEFAULT_QE = 0.6
SHOWN, OFF_SCREEN, OFF_SENSOR, TOO_FAINT = (
    "shown",
    "outside the screen",
    "outside the camera frame",
    "below one display DN",
)
STAR_STATES = (SHOWN, OFF_SCREEN, OFF_SENSOR, TOO_FAINT)
EDGE_PX = 10.0  # a star's intended camera pixel lies this far inside the frame to be shown
RESPONSE_GRID_PX = 96  # spacing of the single full-scale pixels the pixel response is measured on


def camera_zero_point(focal_length_mm: float, f_number: float, qe: float = DEFAULT_QE) -> float:
    """e-/s a magnitude-0 star gives at a camera of this pupil (V band, quantum efficiency qe)."""
    pupil_cm2 = np.pi * (focal_length_mm / f_number / 20.0) ** 2
    return float(V0_PHOTONS_PER_S_CM2 * pupil_cm2 * qe)


@dataclass(frozen=True)
class SkyRadiometry:
    """A star's electrons at the camera and the display flux that gives them."""

    zero_point_e_per_s: float  # a magnitude-0 star at the camera
    pixel_response_e_per_us: float  # one display pixel at full scale, at the camera, 0 dB

    def electrons_per_s(self, magnitude: ArrayLike) -> NDArray[np.float64]:
        """Pogson's law at the camera: e-/s = ZP 10^(-0.4 m)."""
        return self.zero_point_e_per_s * 10.0 ** (-0.4 * np.asarray(magnitude, dtype=float))

    def display_flux(self, magnitude: ArrayLike) -> NDArray[np.float64]:
        """The relative display flux (1: one pixel at full scale) giving those electrons."""
        return self.electrons_per_s(magnitude) * 1e-6 / self.pixel_response_e_per_us


def display_range_warning(
    radiometry: SkyRadiometry, curve: RadiometricCurve, magnitudes: ArrayLike
) -> str | None:
    """Advice when the sky uses little of the display's range: its brightest star needs under
    half of one pixel's full scale, so its faintest light their pixels at a few DN, where one DN
    is a coarse flux step that moves a three-pixel split's barycentre. The neutral-density filter
    that puts the brightest star at full scale is named, with the faintest one's DN before and
    after (its brightest pixel holds at least a third of its flux)."""
    values = np.asarray(magnitudes, dtype=float)
    if not values.size:
        return None
    brightest, faintest = radiometry.display_flux([values.min(), values.max()])
    if brightest >= 0.5:
        return None
    density = np.floor(10 * np.log10(1 / brightest)) / 10  # stays at or below full scale
    gain = 10.0**density
    now, then = curve.dn_for(np.array([faintest / 3, faintest / 3 * gain]))
    return (
        f"the display is {1 / brightest:.0f}x brighter than this sky needs: its brightest star "
        f"(magnitude {values.min():.2f}) takes {100 * brightest:.0f} % of one pixel's full scale "
        f"and its faintest (magnitude {values.max():.2f}) lights its pixels at {int(now)} DN, "
        f"where one DN step moves its position; a neutral-density filter of OD {density:.1f} in "
        f"front of the screen (or a dimmer display setting) puts the brightest at full scale and "
        f"the faintest at {int(then)} DN"
    )


def measure_pixel_response(bench: Bench, calibration: Calibration) -> float:
    """e-/us at the camera (0 dB) from one display pixel at full scale, measured: a grid of single
    full-scale pixels in the region the camera sees, auto-exposed (the camera's exposure is put
    back after), each spot's flux over the exposure and the camera's conversion gain (median
    over the spots)."""
    display, camera = bench.display, bench.camera
    screen = calibration.screen
    xs = np.arange(RESPONSE_GRID_PX, screen.width - RESPONSE_GRID_PX, RESPONSE_GRID_PX)
    ys = np.arange(RESPONSE_GRID_PX, screen.height - RESPONSE_GRID_PX, RESPONSE_GRID_PX)
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    seen = project_distorted(screen.los(grid), calibration.camera)
    inside = np.all(
        (seen > EDGE_PX) & (seen < [camera.width - EDGE_PX, camera.height - EDGE_PX]), 1
    )
    frame = np.zeros(
        (display.height, display.width), np.uint8 if display.bit_depth <= 8 else np.uint16
    )
    frame[grid[inside, 1], grid[inside, 0]] = (1 << display.bit_depth) - 1
    before = camera.exposure_us
    try:
        auto_expose(bench, frame)
        grabbed = show_and_grab(bench, frame)
    finally:
        camera.set_exposure(before)
    spots = spots_for(grabbed)
    unsaturated = spots.peak_dn < 0.9 * ((1 << grabbed.bit_depth) - 1)
    if unsaturated.sum() < max(5, inside.sum() // 4):
        raise RetinaError(
            f"the pixel response needs unsaturated spots of single display pixels; "
            f"{int(unsaturated.sum())} of {int(inside.sum())} were found at "
            f"{grabbed.exposure_us:.0f} us: lower the exposure or the gain"
        )
    gain = camera.preset.noise.conversion_gain_dn_per_e * 10.0 ** (grabbed.gain_db / 20.0)
    return float(np.median(spots.flux_dn[unsaturated]) / gain / grabbed.exposure_us)


@dataclass(frozen=True)
class SkyScene:
    """A compensated star scene: the display DN frame and, per star, whether it is shown, and
    whether the display could give it its flux (a saturated star is shown dimmed to full scale,
    at its position)."""

    display_dn: NDArray
    state: NDArray[np.str_]  # (N,), one of STAR_STATES
    saturated: NDArray[np.bool_]  # (N,): a pixel of the star needed more than full scale
    intended_px: NDArray[np.float64]  # (N, 2): where the camera should see each star (K_f)
    flux_ratio: NDArray[np.float64]  # (N,): shown flux / wanted flux (NaN when not shown)

    @property
    def shown(self) -> NDArray[np.bool_]:
        return self.state == SHOWN


def sky_scene(
    calibration: Calibration,
    los_camera: ArrayLike,
    display_flux: ArrayLike,
    mode: PointMode,
    curve: RadiometricCurve,
    bench: Bench | None = None,
    allow_other_bench: bool = False,
) -> SkyScene:
    """The display frame of stars seen along these camera-frame lines of sight (unit vectors,
    (N, 3), or (N, S, 3) for S sub-steps along each star's track over the exposure, sharing the
    star's flux) at these relative display fluxes.

    A calibration of another camera or display than `bench`'s is refused (OtherBenchError)
    unless `allow_other_bench`, as in the campaign runner.
    """
    if mode not in POINT_MODES:
        raise RetinaError(f"point-source mode must be one of {POINT_MODES}, got {mode!r}")
    if bench is not None:
        check_calibration_bench(calibration, bench, allow_other_bench)
    vectors = np.asarray(los_camera, dtype=np.float64)
    if vectors.ndim == 2:
        vectors = vectors[:, None, :]
    flux = np.asarray(display_flux, dtype=np.float64)
    if vectors.ndim != 3 or vectors.shape[2] != 3 or flux.shape != (len(vectors),):
        raise RetinaError(
            f"stars need (N, 3) or (N, S, 3) lines of sight and N fluxes, got {vectors.shape} "
            f"and {flux.shape}"
        )
    if not (np.all(np.isfinite(vectors)) and np.all(np.isfinite(flux)) and np.all(flux >= 0)):
        raise RetinaError("star lines of sight and fluxes must be finite, fluxes >= 0")
    n, steps = vectors.shape[:2]
    screen, camera = calibration.screen, calibration.camera
    state = np.full(n, SHOWN, dtype=object)
    ahead = np.all(vectors[..., 2] > 1e-6, axis=1)
    state[~ahead] = OFF_SENSOR
    los = np.zeros((n, steps, 2))
    los[ahead] = vectors[ahead, :, :2] / vectors[ahead, :, 2:]
    mid = los[:, steps // 2]
    intended = np.full((n, 2), np.nan)
    intended[ahead] = project_distorted(mid[ahead], camera)
    margin = [camera.width - 1 - EDGE_PX, camera.height - 1 - EDGE_PX]
    on_sensor = np.zeros(n, bool)
    on_sensor[ahead] = np.all((intended[ahead] >= EDGE_PX) & (intended[ahead] <= margin), axis=1)
    state[ahead & ~on_sensor] = OFF_SENSOR
    # where the display must light each sub-step: D^-1 of its intended screen pixel (section 5.3)
    shown_px = np.full((n, steps, 2), np.nan)
    candidates = np.flatnonzero(on_sensor)
    if candidates.size:
        targets = screen.pixels(los[candidates].reshape(-1, 2))
        shown_px[candidates] = upstream_screen_px(calibration, targets).reshape(-1, steps, 2)
    inside = np.all((shown_px >= 1) & (shown_px <= [screen.width - 2, screen.height - 2]), axis=2)
    state[on_sensor & ~np.all(inside, axis=1)] = OFF_SCREEN
    drawn = np.flatnonzero(state == SHOWN)
    split = _split(shown_px[drawn].reshape(-1, 2), np.repeat(flux[drawn] / steps, steps), mode)
    per_star = split.pixels.shape[1] * steps  # 3 (or 1) lit pixels per sub-step
    pixels = split.pixels.reshape(len(drawn), per_star, 2)
    wanted = split.intensities.reshape(len(drawn), per_star)
    # a star brighter than its pixels can show is dimmed as a whole, not clipped pixel by pixel:
    # it loses flux but keeps its barycentre, the position the split put it at
    peak = wanted.max(axis=1, initial=0.0)
    wanted = wanted / np.maximum(peak, 1.0)[:, None]
    image = np.zeros((screen.height, screen.width))
    np.add.at(image, (pixels[..., 1], pixels[..., 0]), wanted)
    dn = display_frame(image, curve)
    # each star's share of its pixels, as shown: none of them lit, or one beyond full scale
    total = image[pixels[..., 1], pixels[..., 0]]
    lit = curve.radiance(dn[pixels[..., 1], pixels[..., 0]])
    share = np.divide(wanted, total, out=np.zeros_like(wanted), where=total > 0)
    rendered = (share * lit).sum(axis=1)
    ratio = np.full(n, np.nan)
    ratio[drawn] = rendered / np.where(flux[drawn] > 0, flux[drawn], np.inf)
    saturated = np.zeros(n, bool)
    saturated[drawn] = (peak > 1.0) | np.any(total > 1.0, axis=1)
    state[drawn[rendered <= 0]] = TOO_FAINT
    return SkyScene(dn, state.astype(str), saturated, intended, ratio)


def _split(targets_px: NDArray, flux: NDArray, mode: PointMode) -> PixelSplit:
    if mode == "subpixel":
        return three_pixel_split(targets_px, flux)
    nearest = np.rint(targets_px).astype(np.int64)
    return PixelSplit(nearest[:, None, :], flux[:, None])
