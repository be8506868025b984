"""Where screen pixels land on the camera (through a calibration's D) and the light measured
there: box apertures summed from an integral image, patch masks, the screen region seen."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.errors import RetinaError


def camera_px(calibration: Calibration, xy_screen_px: ArrayLike) -> NDArray[np.float64]:
    """Camera pixels (x, y) where the calibrated facility images these screen pixels (D)."""
    los = calibration.model.forward(calibration.screen.los(xy_screen_px))
    return project_distorted(los, calibration.camera)


def seen_region(calibration: Calibration, margin_px: float = 0.0) -> ScreenRegion:
    """Whole screen pixels whose images lie in the camera frame (through D), `margin_px` camera
    px inside its edges, within the screen: the largest box inside the frame's outline."""
    camera, screen = calibration.camera, calibration.screen
    w, h, m = camera.width - 1.0, camera.height - 1.0, margin_px
    edge = np.linspace(0.0, 1.0, 128)
    sides = [
        np.column_stack([m + edge * (w - 2 * m), np.full_like(edge, v)]) for v in (m, h - m)
    ] + [np.column_stack([np.full_like(edge, u), m + edge * (h - 2 * m)]) for u in (m, w - m)]
    seen = [screen.pixels(calibration.model.inverse(camera_los(s, camera))) for s in sides]
    # top/bottom rows of the frame bound the screen in one axis, left/right in the other
    span = np.array([np.ptp(s, axis=0) for s in seen])  # which screen axis each side runs along
    along_x = [s for s, d in zip(seen, span, strict=True) if d[0] >= d[1]]
    along_y = [s for s, d in zip(seen, span, strict=True) if d[0] < d[1]]
    if len(along_x) != 2 or len(along_y) != 2:
        raise RetinaError("the calibration maps the camera frame's edges onto no screen box")
    y_lo, y_hi = sorted(along_x, key=lambda s: s[:, 1].mean())
    x_lo, x_hi = sorted(along_y, key=lambda s: s[:, 0].mean())
    x0 = max(np.ceil(x_lo[:, 0].max()), 0.0)
    x1 = min(np.floor(x_hi[:, 0].min()), screen.width - 1.0)
    y0 = max(np.ceil(y_lo[:, 1].max()), 0.0)
    y1 = min(np.floor(y_hi[:, 1].min()), screen.height - 1.0)
    if x1 <= x0 or y1 <= y0:
        raise RetinaError(
            "the calibration puts no screen pixel inside the camera frame; recalibrate the bench"
        )
    return ScreenRegion(float(x0), float(y0), float(x1), float(y1))


def _outline_px(calibration: Calibration, region: ScreenRegion) -> NDArray[np.int32]:
    """The image of a screen box's outline through D (camera px, a cv2.fillPoly polygon)."""
    edge = np.linspace(0.0, 1.0, 32)
    x0, y0, x1, y1 = region.x0, region.y0, region.x1, region.y1
    outline = np.vstack(
        [
            np.column_stack([x0 + edge * (x1 - x0), np.full_like(edge, y0)]),
            np.column_stack([np.full_like(edge, x1), y0 + edge * (y1 - y0)]),
            np.column_stack([x1 - edge * (x1 - x0), np.full_like(edge, y1)]),
            np.column_stack([np.full_like(edge, x0), y1 - edge * (y1 - y0)]),
        ]
    )
    return np.rint(camera_px(calibration, outline)).astype(np.int32).reshape(-1, 1, 2)


def patch_mask(calibration: Calibration, region: ScreenRegion) -> NDArray[np.bool_]:
    """Camera pixels inside the image of a screen box (its outline mapped through D)."""
    mask = np.zeros((calibration.camera.height, calibration.camera.width), np.uint8)
    cv2.fillPoly(mask, [_outline_px(calibration, region)], 1)
    return mask.astype(bool)


def patch_labels(calibration: Calibration, regions: list[ScreenRegion]) -> NDArray[np.int32]:
    """Camera image labelling the images of screen boxes: n + 1 inside box n's, 0 elsewhere."""
    labels = np.zeros((calibration.camera.height, calibration.camera.width), np.int32)
    for n, region in enumerate(regions):
        cv2.fillPoly(labels, [_outline_px(calibration, region)], n + 1)
    return labels


def integral_image(image: NDArray) -> NDArray[np.float64]:
    """Summed-area table of an image, (H + 1, W + 1), float64."""
    return cv2.integral(np.asarray(image, dtype=np.float64), sdepth=cv2.CV_64F)


def box_sums(table: NDArray[np.float64], centres_px: NDArray, half: int) -> NDArray[np.float64]:
    """Sums over (2 half + 1)^2 boxes centred on the nearest pixels of `centres_px` (x, y), from
    an integral image; boxes must lie inside the image (see boxes_inside)."""
    cols, rows = np.rint(centres_px).astype(np.int64).T
    top, bottom = rows - half, rows + half + 1
    left, right = cols - half, cols + half + 1
    return table[bottom, right] - table[top, right] - table[bottom, left] + table[top, left]


def boxes_inside(centres_px: NDArray, half: int, width: int, height: int) -> NDArray[np.bool_]:
    """Whether each box of box_sums lies wholly in a width x height image."""
    cols, rows = np.rint(centres_px).T
    return (cols - half >= 0) & (cols + half < width) & (rows - half >= 0) & (rows + half < height)
