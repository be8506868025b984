"""Upstream pixelic compensation (paper section 5.1, figure upstreamCompensation).

A point meant at screen position p (LoS l = K_s^-1 p) is displayed at q = K_s D^-1(l), so the
camera sees D(K_s^-1 q) = l. A whole display image is remapped: each output display pixel q
samples the intended image at p = K_s D(K_s^-1 q). The maps are built once (cv2.convertMaps to
fixed point) and reused frame after frame.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.remap import PrecomputedRemap


def upstream_screen_px(calibration: Calibration, targets_px: ArrayLike) -> NDArray[np.float64]:
    """Sub-pixel screen positions to display so the camera sees the targets' intended LoSes."""
    screen = calibration.screen
    return screen.pixels(calibration.model.inverse(screen.los(targets_px)))


def pixelic_points(calibration: Calibration, targets_px: ArrayLike) -> NDArray[np.int64]:
    """The nearest display pixel of each compensated target (one lit pixel per point)."""
    return np.rint(upstream_screen_px(calibration, targets_px)).astype(np.int64)


def upstream_maps(calibration: Calibration) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Float maps (map_x, map_y) of shape (height, width): where each output pixel samples."""
    screen = calibration.screen
    # K_s is diagonal: the screen LoSes of the pixel grid form a tensor grid
    los_x = (np.arange(screen.width) - screen.centre_px[0]) / screen.focal_px
    los_y = (np.arange(screen.height) - screen.centre_px[1]) / screen.focal_px
    seen = calibration.model.forward_on_grid(los_x, los_y)
    p = seen * screen.focal_px + screen.centre_px
    return p[:, :, 0].astype(np.float32), p[:, :, 1].astype(np.float32)


class PixelicCompensator(PrecomputedRemap):
    """Remaps whole display images through the calibration; build once, apply per frame."""

    def __init__(self, calibration: Calibration, interpolation: int = cv2.INTER_LINEAR) -> None:
        map_x, map_y = upstream_maps(calibration)
        super().__init__(
            map_x, map_y, interpolation, "render the scene at the display's resolution"
        )
