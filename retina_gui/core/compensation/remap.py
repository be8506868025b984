"""Whole-frame resampling with maps built once (OpenCV fixed-point maps), reused per frame."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from retina_gui.core.errors import RetinaError


class PrecomputedRemap:
    """cv2.remap of frames of one size through maps (map_x, map_y) converted once to fixed point.

    `fix` completes the error message for a frame of another size.
    """

    def __init__(
        self,
        map_x: NDArray[np.float32],
        map_y: NDArray[np.float32],
        interpolation: int,
        fix: str,
    ) -> None:
        self.height, self.width = map_x.shape
        self.map_xy, self.map_frac = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        self.interpolation = interpolation
        self._fix = fix

    def apply(self, image: NDArray) -> NDArray:
        """The resampled frame (same dtype and channels; black outside the source frame)."""
        image = np.asarray(image)
        if image.shape[:2] != (self.height, self.width):
            raise RetinaError(
                f"the image is {image.shape[1]}x{image.shape[0]} px but {self.width}x"
                f"{self.height} px are expected: {self._fix}"
            )
        return cv2.remap(
            image,
            self.map_xy,
            self.map_frac,
            self.interpolation,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
