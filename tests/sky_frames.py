"""Ideal star-tracker frames rendered straight from the truth, for the sky tests and benchmarks:
catalogue stars projected at a known attitude through the camera model, centroid noise added,
some stars missing and some false stars, in shuffled order."""

from __future__ import annotations

import functools
import tempfile
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from hardware.base import CameraIntrinsics
from retina_gui.core.hil.sky.catalogue import StarCatalogue, load_hipparcos
from retina_gui.core.hil.sky.field import field_stars

EPOCH = 2025.0


@functools.lru_cache(maxsize=4)
def hipparcos(magnitude_limit: float) -> StarCatalogue:
    """The Hipparcos catalogue at EPOCH, cached in a temporary directory (not the user's)."""
    return load_hipparcos(magnitude_limit, EPOCH, cache=_cache_dir())


@functools.lru_cache(maxsize=1)
def _cache_dir() -> str:
    return tempfile.mkdtemp(prefix="retina-sky-cache-")


@dataclass(frozen=True)
class IdealFrame:
    centroids_px: NDArray[np.float64]
    brightness: NDArray[np.float64]
    true_ids: NDArray[np.int64]  # -1 for a false star
    double: NDArray[np.bool_]  # part of a pair closer than 2 px


def ideal_frame(
    catalogue: StarCatalogue,
    attitude: Rotation,
    intrinsics: CameraIntrinsics,
    rng: np.random.Generator,
    sigma_px: float = 0.05,
    missing: float = 0.05,
    false_stars: int = 3,
) -> IdealFrame:
    truth = field_stars(catalogue, attitude, intrinsics, double_separation_px=2.0)
    keep = rng.random(len(truth.rows)) >= missing
    xy = truth.xy_px[keep] + rng.normal(0.0, sigma_px, (int(keep.sum()), 2))
    fake = rng.uniform(
        [-0.5, -0.5], [intrinsics.width - 0.5, intrinsics.height - 0.5], (false_stars, 2)
    )
    magnitude = np.concatenate(
        [truth.magnitudes[keep], rng.uniform(2.0, catalogue.magnitudes.max(), false_stars)]
    )
    order = rng.permutation(len(magnitude))
    return IdealFrame(
        centroids_px=np.vstack([xy, fake])[order],
        brightness=10 ** (-0.4 * magnitude[order]),
        true_ids=np.concatenate([truth.ids[keep], np.full(false_stars, -1)])[order],
        double=np.concatenate([truth.double[keep], np.zeros(false_stars, bool)])[order],
    )
