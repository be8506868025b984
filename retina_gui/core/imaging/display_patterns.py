"""Frames to show on the bench's display: alignment aids and a dot grid (exact display size).

Coordinates are display pixels (OpenCV convention); the display centre is ((w-1)/2, (h-1)/2).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from retina_gui.core.errors import RetinaError

PATTERNS = ("none", "centre cross", "grid", "dots", "edge markers")


def full_level(bit_depth: int) -> int:
    return (1 << bit_depth) - 1


def blank(width: int, height: int, bit_depth: int = 8) -> NDArray:
    if width <= 0 or height <= 0:
        raise RetinaError(f"a display frame needs a positive size, got {width}x{height}")
    if bit_depth not in range(1, 17):
        raise RetinaError(f"display bit depth must be 1..16, got {bit_depth}")
    return np.zeros((height, width), dtype=np.uint8 if bit_depth <= 8 else np.uint16)


def dot_grid_px(
    width: int, height: int, columns: int = 9, rows: int = 7, margin_frac: float = 0.1
) -> NDArray[np.float64]:
    """Dot centres (N, 2) on integer pixels, a grid symmetric about (and through) the centre.

    Odd `columns` and `rows` put a dot on the display centre (rounded to a pixel).
    """
    if columns < 1 or rows < 1 or not 0 <= margin_frac < 0.5:
        raise RetinaError(
            f"a dot grid needs columns, rows >= 1 and a margin in [0, 0.5), got "
            f"{columns}x{rows}, margin {margin_frac}"
        )
    cx, cy = (width - 1) / 2, (height - 1) / 2
    half_x = (width - 1) * (0.5 - margin_frac)
    half_y = (height - 1) * (0.5 - margin_frac)
    xs = np.round(cx + np.linspace(-half_x, half_x, columns))
    ys = np.round(cy + np.linspace(-half_y, half_y, rows))
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def dots(
    width: int, height: int, centres_px: NDArray, radius_px: int = 2, bit_depth: int = 8
) -> NDArray:
    """Filled discs of `radius_px` at integer centres, at full level."""
    frame = blank(width, height, bit_depth)
    level = full_level(bit_depth)
    for x, y in np.asarray(centres_px, dtype=int):  # a few dozen dots: drawing, not a hot path
        cv2.circle(frame, (int(x), int(y)), radius_px, level, thickness=-1)
    return frame


def centre_cross(width: int, height: int, bit_depth: int = 8, thickness_px: int = 1) -> NDArray:
    """A full-width and full-height cross through the display centre."""
    frame = blank(width, height, bit_depth)
    level = full_level(bit_depth)
    cx, cy = width // 2, height // 2
    half = thickness_px // 2
    frame[cy - half : cy - half + thickness_px, :] = level
    frame[:, cx - half : cx - half + thickness_px] = level
    return frame


def grid(width: int, height: int, spacing_px: int = 120, bit_depth: int = 8) -> NDArray:
    """Lines every `spacing_px` through the centre, one pixel wide."""
    if spacing_px < 2:
        raise RetinaError(f"grid spacing must be at least 2 px, got {spacing_px}")
    frame = blank(width, height, bit_depth)
    level = full_level(bit_depth)
    cx, cy = width // 2, height // 2
    frame[np.arange(cy % spacing_px, height, spacing_px), :] = level
    frame[:, np.arange(cx % spacing_px, width, spacing_px)] = level
    return frame


def edge_markers(
    width: int, height: int, length_px: int = 60, thickness_px: int = 3, bit_depth: int = 8
) -> NDArray:
    """Corner brackets and mid-edge ticks that show where the display's edges fall in the camera."""
    frame = blank(width, height, bit_depth)
    level = full_level(bit_depth)
    t, n = thickness_px, length_px
    for rows in (slice(0, t), slice(height - t, height)):
        for cols in (slice(0, n), slice(width - n, width)):
            frame[rows, cols] = level
    for cols in (slice(0, t), slice(width - t, width)):
        for rows in (slice(0, n), slice(height - n, height)):
            frame[rows, cols] = level
    cx, cy = width // 2, height // 2
    frame[0:n, cx - t // 2 : cx - t // 2 + t] = level
    frame[height - n :, cx - t // 2 : cx - t // 2 + t] = level
    frame[cy - t // 2 : cy - t // 2 + t, 0:n] = level
    frame[cy - t // 2 : cy - t // 2 + t, width - n :] = level
    return frame


def render_pattern(name: str, width: int, height: int, bit_depth: int = 8) -> NDArray:
    """The frame for one of `PATTERNS`."""
    if name == "none":
        return blank(width, height, bit_depth)
    if name == "centre cross":
        return centre_cross(width, height, bit_depth)
    if name == "grid":
        return grid(width, height, bit_depth=bit_depth)
    if name == "dots":
        return dots(width, height, dot_grid_px(width, height), bit_depth=bit_depth)
    if name == "edge markers":
        return edge_markers(width, height, bit_depth=bit_depth)
    raise RetinaError(f"unknown display pattern {name!r}; choose one of {', '.join(PATTERNS)}")
