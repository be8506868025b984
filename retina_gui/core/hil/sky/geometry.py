"""Unit-vector geometry shared by the sky's modules: angles between directions, chords."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

BORESIGHT = np.array([0.0, 0.0, 1.0])  # camera +z


def angle_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad) between vectors along the last axis: atan2(|a x b|, a . b), exact near 0
    where acos(a . b) is not."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def chord(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Chord length between unit vectors `angle_rad` apart (the k-d tree's distance)."""
    return 2 * np.sin(np.minimum(np.asarray(angle_rad, dtype=float), np.pi) / 2)
