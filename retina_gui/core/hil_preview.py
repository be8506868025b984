"""A HIL run of one scene, measured (ARCHITECTURE "data flow of a HIL run", paper sections 5-6).

scene -> upstream compensation (pixelic remap of an image, the nearest pixel or the three-pixel
split of point sources) -> display DN -> camera frame -> centroids / limb -> camera LoS ->
compared with the scene's intended LoS through the calibration's screen camera K_s. Errors come
from the acquired frame only, never from the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from hardware.base import RadiometricCurve
from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.centroids import detect_spots
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.calibration.statistics import angular_error_arcsec, pixel_error, summary
from retina_gui.core.compensation.pixelic import pixelic_points, upstream_screen_px
from retina_gui.core.compensation.radiometry import intensity_to_dn
from retina_gui.core.compensation.subpixel import PixelSplit, accumulate, three_pixel_split
from retina_gui.core.errors import RetinaError
from retina_gui.core.scenes import MoonScene, StarField

PointMode = Literal["pixelic", "subpixel"]
POINT_MODES = ("pixelic", "subpixel")
LIMB_SAMPLES = 180  # limb directions probed on the lit side
LIMB_REACH_PX = 8.0  # radial profile half-length, camera px
LIMB_STEP_PX = 0.05
LIT_FRACTION = 0.5  # a limb point is lit when the scene just inside it is this bright (of max)


def star_display_image(
    calibration: Calibration | None, field: StarField, mode: PointMode
) -> NDArray[np.float64]:
    """Relative-intensity display image of the stars, compensated upstream (None: uncompensated).

    pixelic: each star's flux in the nearest pixel of its compensated position; subpixel: the
    three-pixel split at the compensated sub-pixel position (section 5.3).
    """
    if mode not in POINT_MODES:
        raise RetinaError(f"point-source mode must be one of {POINT_MODES}, got {mode!r}")
    if calibration is None:
        raise RetinaError("no calibration is loaded: calibrate the bench or load a calibration")
    screen = calibration.screen
    if mode == "subpixel":
        split = three_pixel_split(upstream_screen_px(calibration, field.xy_px), field.flux)
    else:
        nearest = pixelic_points(calibration, field.xy_px)[:, None, :]
        split = PixelSplit(nearest, field.flux[:, None])
    image, _ = accumulate(split, screen.width, screen.height)
    return image


def visible_stars(calibration: Calibration, field: StarField, margin_px: float = 10.0) -> StarField:
    """The stars the facility can show and the camera can see once compensated: the compensated
    screen position is on the display and the intended LoS lands `margin_px` inside the frame."""
    screen, camera = calibration.screen, calibration.camera
    shown = upstream_screen_px(calibration, field.xy_px)
    seen = project_distorted(screen.los(field.xy_px), camera)
    keep = np.all((shown >= 1) & (shown <= [screen.width - 2, screen.height - 2]), axis=1)
    keep &= np.all(
        (seen >= margin_px)
        & (seen <= [camera.width - 1 - margin_px, camera.height - 1 - margin_px]),
        axis=1,
    )
    return StarField(field.xy_px[keep], field.magnitude[keep], field.flux[keep])


def display_frame(image: NDArray, curve: RadiometricCurve) -> NDArray:
    """Display DN of a relative-intensity image (brighter than the display can show: clipped)."""
    return intensity_to_dn(np.clip(image, 0.0, None), curve, clip=True)


@dataclass(frozen=True)
class StarErrors:
    """Per-star errors of an acquired star field, and their statistics."""

    targets_px: NDArray[np.float64]  # intended screen positions of the matched stars
    spots_px: NDArray[np.float64]  # their centroids in the camera frame
    error_arcsec: NDArray[np.float64]
    error_px: NDArray[np.float64]  # (N, 2): K_f l_seen - K_f l_intended
    statistics: dict


def star_errors(calibration: Calibration, field: StarField, frame: NDArray, bit_depth: int):
    """Centroid errors vs the intended LoS of each star (arcsec, and camera px through K_f)."""
    screen, camera = calibration.screen, calibration.camera
    spots = detect_spots(frame, saturation_dn=(1 << bit_depth) - 1)
    predicted = project_distorted(screen.los(field.xy_px), camera)
    match = associate(predicted, spots.xy_px, (camera.width, camera.height))
    targets = field.xy_px[match.dot_index]
    seen_px = spots.xy_px[match.spot_index]
    intended = screen.los(targets)
    seen = camera_los(seen_px, camera)
    error_arcsec = angular_error_arcsec(intended, seen)
    error_px = pixel_error(intended, seen, camera)
    statistics = {
        "stars": len(field),
        "matched": len(targets),
        "unmatched_stars": len(match.unmatched_dots),
        "outside_stars": len(match.outside_dots),
        "unmatched_spots": len(match.unmatched_spots),
        "error_arcsec": summary(error_arcsec),
        "error_px": summary(np.linalg.norm(error_px, axis=1)),
    }
    return StarErrors(targets, seen_px, error_arcsec, error_px, statistics)


@dataclass(frozen=True)
class LimbErrors:
    """Radial offsets of the acquired Moon limb from the intended one, along lit directions."""

    limb_px: NDArray[np.float64]  # intended limb points in the camera frame (N, 2)
    offset_px: NDArray[np.float64]  # measured minus intended radius, camera px (+ outwards)
    offset_arcsec: NDArray[np.float64]  # the same as an angle (signed)
    statistics: dict


def lit_limb_points(moon: MoonScene, n: int = LIMB_SAMPLES) -> NDArray[np.float64]:
    """Points of the truth limb (screen px) where the disc just inside is lit."""
    limb = moon.limb.points(4 * n)
    inside = moon.limb.centre_px + 0.92 * (limb - moon.limb.centre_px)
    level = cv2.remap(
        moon.image.astype(np.float32),
        inside[:, 0].astype(np.float32).reshape(1, -1),
        inside[:, 1].astype(np.float32).reshape(1, -1),
        cv2.INTER_LINEAR,
    ).ravel()
    lit = limb[level >= LIT_FRACTION * moon.image.max()]
    return lit[:: max(len(lit) // n, 1)]


def limb_errors(calibration: Calibration, moon: MoonScene, frame: NDArray) -> LimbErrors:
    """Where the acquired limb is along rays from the intended centre (half-level crossing)."""
    screen, camera = calibration.screen, calibration.camera
    limb_screen = lit_limb_points(moon)
    if len(limb_screen) < 8:
        raise RetinaError("the Moon shows almost no lit limb; lower the phase angle")
    limb = project_distorted(screen.los(limb_screen), camera)
    centre = project_distorted(screen.los(moon.limb.centre_px), camera)[0]
    outward = limb - centre
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    steps = np.arange(-LIMB_REACH_PX, LIMB_REACH_PX + LIMB_STEP_PX / 2, LIMB_STEP_PX)
    samples = limb[:, None, :] + steps[None, :, None] * outward[:, None, :]
    profile = cv2.remap(
        np.asarray(frame, dtype=np.float32),
        samples[..., 0].astype(np.float32),
        samples[..., 1].astype(np.float32),
        cv2.INTER_LINEAR,
    ).astype(np.float64)
    k = len(steps) // 8
    inner, outer = profile[:, :k].mean(axis=1), profile[:, -k:].mean(axis=1)
    half = (inner + outer) / 2
    below = profile < half[:, None]
    # first sample below half level walking outwards from the inner end
    first = np.argmax(below, axis=1)
    valid = below.any(axis=1) & (first > 0) & (inner - outer > 0)
    i = np.clip(first, 1, len(steps) - 1)
    rows = np.arange(len(limb))
    p0, p1 = profile[rows, i - 1], profile[rows, i]
    fraction = (p0 - half) / np.where(p0 != p1, p0 - p1, 1.0)
    offset = steps[i - 1] + fraction * LIMB_STEP_PX
    limb, offset, outward = limb[valid], offset[valid], outward[valid]
    if len(offset) == 0:
        raise RetinaError("no limb edge found in the camera frame; check exposure and calibration")
    seen = camera_los(limb + offset[:, None] * outward, camera)
    offset_arcsec = np.sign(offset) * angular_error_arcsec(camera_los(limb, camera), seen)
    statistics = {
        "limb_points": len(offset),
        "mean_offset_px": float(offset.mean()),
        "median_offset_px": float(np.median(offset)),
        "mean_offset_arcsec": float(offset_arcsec.mean()),
        "abs_offset_px": summary(np.abs(offset)),
        "abs_offset_arcsec": summary(np.abs(offset_arcsec)),
    }
    return LimbErrors(limb, offset, offset_arcsec, statistics)


def error_heat_map(
    xy_px: NDArray, values: NDArray, width: int, height: int, cell_px: int = 128
) -> NDArray[np.float64]:
    """Mean of `values` per cell_px square of a width x height frame (NaN where empty)."""
    nx, ny = int(np.ceil(width / cell_px)), int(np.ceil(height / cell_px))
    cells = np.clip((np.asarray(xy_px) // cell_px).astype(np.int64), 0, [nx - 1, ny - 1])
    flat = cells[:, 1] * nx + cells[:, 0]
    total = np.bincount(flat, weights=values, minlength=nx * ny)
    count = np.bincount(flat, minlength=nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (total / count).reshape(ny, nx)
