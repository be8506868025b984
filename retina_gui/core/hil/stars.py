"""Star fields on the bench (paper section 6.1): the stars the facility can show, the display
image of their compensated point sources, and each star's centroid error on the camera frame.

scene -> upstream compensation (the nearest pixel, or the three-pixel split of point sources) ->
display DN -> camera frame -> centroids -> camera LoS -> compared with the star's intended LoS
through the calibration's screen camera K_s. Errors come from the acquired frame only, never
from the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from retina_gui.core.calibration.association import associate
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.calibration.statistics import angular_error_arcsec, pixel_error, summary
from retina_gui.core.compensation.pixelic import pixelic_points, upstream_screen_px
from retina_gui.core.compensation.subpixel import PixelSplit, accumulate, three_pixel_split
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.scenes import StarField, gaussian_split
from retina_gui.core.imaging.auto_exposure import saturation_dn
from retina_gui.core.imaging.centroids import Spots, detect_spots

PointMode = Literal["pixelic", "subpixel"]
POINT_MODES = ("pixelic", "subpixel")
# of a star field's stars the exposure may clip: the brightest, as a star tracker exposed for the
# faint ones clips them (reported as saturated, not measured)
STAR_SATURATED_SHARE = 0.02
SATURATED_MATCH_PX = 3.0  # a saturated spot this near a star's predicted pixel is that star


def star_display_image(
    calibration: Calibration | None, field: StarField, mode: PointMode, psf_sigma_px: float = 0.0
) -> NDArray[np.float64]:
    """Relative-intensity display image of the stars, compensated upstream (None: uncompensated).

    pixelic: each star at the nearest pixel of its compensated position; subpixel: at the
    compensated sub-pixel position (section 5.3). Point sources (psf_sigma_px 0) light that one
    pixel or the three-pixel split; defocused stars are Gaussian spots centred there.
    """
    if mode not in POINT_MODES:
        raise RetinaError(f"point-source mode must be one of {POINT_MODES}, got {mode!r}")
    if calibration is None:
        raise RetinaError("no calibration is loaded: calibrate the bench or load a calibration")
    screen = calibration.screen
    if mode == "subpixel":
        shown = upstream_screen_px(calibration, field.xy_px)
    else:
        shown = pixelic_points(calibration, field.xy_px).astype(np.float64)
    if psf_sigma_px > 0:
        split = gaussian_split(shown, field.flux, psf_sigma_px)
    elif mode == "subpixel":
        split = three_pixel_split(shown, field.flux)
    else:
        split = PixelSplit(shown.astype(np.int64)[:, None, :], field.flux[:, None])
    image, _ = accumulate(split, screen.width, screen.height)
    return image


@dataclass(frozen=True)
class StarVisibility:
    """The stars a frame can show, and how many it cannot by reason."""

    field: StarField  # the stars the facility shows and the camera sees
    off_screen: int  # seen by the camera, but compensated off the display (sensor coverage)
    off_camera: int  # intended LoS outside the camera frame's margin


def star_visibility(
    calibration: Calibration, field: StarField, margin_px: float = 10.0
) -> StarVisibility:
    """The stars the facility can show and the camera can see once compensated: the intended
    LoS lands `margin_px` inside the frame and the compensated screen position is on the display;
    the others are counted by reason (none is dropped silently)."""
    screen, camera = calibration.screen, calibration.camera
    shown = upstream_screen_px(calibration, field.xy_px)
    seen = project_distorted(screen.los(field.xy_px), camera)
    on_screen = np.all((shown >= 1) & (shown <= [screen.width - 2, screen.height - 2]), axis=1)
    on_camera = np.all(
        (seen >= margin_px)
        & (seen <= [camera.width - 1 - margin_px, camera.height - 1 - margin_px]),
        axis=1,
    )
    keep = on_screen & on_camera
    return StarVisibility(
        StarField(field.xy_px[keep], field.magnitude[keep], field.flux[keep]),
        off_screen=int(np.sum(on_camera & ~on_screen)),
        off_camera=int(np.sum(~on_camera)),
    )


def visible_stars(calibration: Calibration, field: StarField, margin_px: float = 10.0) -> StarField:
    """The stars of `field` the facility can show and the camera can see (star_visibility)."""
    return star_visibility(calibration, field, margin_px).field


@dataclass(frozen=True)
class StarErrors:
    """Per-star errors of an acquired star field, and their statistics."""

    targets_px: NDArray[np.float64]  # intended screen positions of the matched stars
    spots_px: NDArray[np.float64]  # their centroids in the camera frame
    error_arcsec: NDArray[np.float64]
    error_px: NDArray[np.float64]  # (N, 2): K_f l_seen - K_f l_intended
    statistics: dict


def star_errors(
    calibration: Calibration,
    field: StarField,
    frame: NDArray,
    bit_depth: int,
    spots: Spots | None = None,
) -> StarErrors:
    """Centroid errors vs the intended LoS of each star (arcsec, and camera px through K_f);
    `spots` are the frame's, when already detected."""
    screen, camera = calibration.screen, calibration.camera
    if spots is None:
        spots = detect_spots(frame, saturation_dn=saturation_dn(bit_depth))
    predicted = project_distorted(screen.los(field.xy_px), camera)
    match = associate(predicted, spots.xy_px, (camera.width, camera.height))
    targets = field.xy_px[match.dot_index]
    seen_px = spots.xy_px[match.spot_index]
    intended = screen.los(targets)
    seen = camera_los(seen_px, camera)
    error_arcsec = angular_error_arcsec(intended, seen)
    error_px = pixel_error(intended, seen, camera)
    clipped = clipped_stars(predicted[match.unmatched_dots], spots)
    statistics = {
        "stars": len(field),
        "matched": len(targets),
        "saturated_stars": clipped,
        "unmatched_stars": len(match.unmatched_dots) - clipped,
        "outside_stars": len(match.outside_dots),
        "unmatched_spots": len(match.unmatched_spots),
        "error_arcsec": summary(error_arcsec),
        "error_px": summary(np.linalg.norm(error_px, axis=1)),
    }
    return StarErrors(targets, seen_px, error_arcsec, error_px, statistics)


def clipped_stars(unmatched_px: NDArray, spots: Spots) -> int:
    """How many unmatched stars (their predicted camera pixels) lie on a spot rejected as
    saturated: shown and seen, but too bright to measure at this exposure."""
    clipped = spots.rejected_xy_px[spots.rejected_reason == "saturated"]
    if len(clipped) == 0 or len(unmatched_px) == 0:
        return 0
    gap = np.linalg.norm(unmatched_px[:, None, :] - clipped[None, :, :], axis=2).min(axis=1)
    return int(np.count_nonzero(gap <= SATURATED_MATCH_PX))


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
