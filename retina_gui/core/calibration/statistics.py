"""Figures of merit of paper section 5.2: angular error (arcsec), 2-D pixel error, PDF/CDF."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.projection import ARCSEC_PER_RAD, as_points, project_ideal
from retina_gui.core.errors import RetinaError

PERCENTILES = (50, 95, 99)


def angular_error_arcsec(los_a: ArrayLike, los_b: ArrayLike) -> NDArray[np.float64]:
    """Angle between LoSes [x, y, 1] pairwise, in arcsec (atan2 of cross and dot: exact at 0)."""
    a, b = as_points(los_a, "LoS"), as_points(los_b, "LoS")
    if a.shape != b.shape:
        raise RetinaError(f"LoS sets differ in size: {a.shape} vs {b.shape}")
    a3 = np.column_stack([a, np.ones(len(a))])
    b3 = np.column_stack([b, np.ones(len(b))])
    cross = np.linalg.norm(np.cross(a3, b3), axis=1)
    return np.arctan2(cross, np.einsum("ij,ij->i", a3, b3)) * ARCSEC_PER_RAD


def pixel_error(
    los_true: ArrayLike, los_estimated: ArrayLike, intrinsics: CameraIntrinsics
) -> NDArray[np.float64]:
    """2-D pixel error K_f l_est - K_f l_true (non-homogeneous), as (N, 2)."""
    return project_ideal(los_estimated, intrinsics) - project_ideal(los_true, intrinsics)


def summary(values: ArrayLike) -> dict[str, float]:
    """mean, p50, p95, p99 and max of a set of non-negative errors."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        raise RetinaError("no errors to summarise: no point was matched; check the acquisition")
    p50, p95, p99 = np.percentile(values, PERCENTILES)
    return {
        "mean": float(values.mean()),
        "p50": float(p50),
        "p95": float(p95),
        "p99": float(p99),
        "max": float(values.max()),
    }


@dataclass(frozen=True)
class Distribution:
    """Histogram of an error: bin edges, probability density and cumulative distribution."""

    edges: NDArray[np.float64]
    pdf: NDArray[np.float64]
    cdf: NDArray[np.float64]


def distribution(values: ArrayLike, bins: int = 50) -> Distribution:
    """PDF (density, integrates to 1) and CDF at the right bin edges of `values`."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        raise RetinaError("no errors to histogram: no point was matched; check the acquisition")
    pdf, edges = np.histogram(values, bins=bins, density=True)
    cdf = np.cumsum(pdf * np.diff(edges))
    return Distribution(edges=edges, pdf=pdf, cdf=cdf)
