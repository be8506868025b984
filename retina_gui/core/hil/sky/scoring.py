"""Attitude errors as paper section 6.1 defines them, and the campaign's attitude summary.

With b1, b2, b3 the camera axes in ICRS (the rows of [BN]; b3 the boresight) and the hats the
estimate's: cross-boresight error angle(b3, b3^), about-boresight error the mean of angle(b1, b1^)
and angle(b2, b2^), and the APE the angle of the whole error rotation [B^N][BN]^T.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from retina_gui.core.calibration.projection import ARCSEC_PER_RAD
from retina_gui.core.hil.sky.geometry import angle_between

APE_LIMIT_ARCSEC = 300.0  # the paper's limit for precise attitude determination
SUMMARY_PERCENTILES = (50, 95, 99)


@dataclass(frozen=True)
class AttitudeErrors:
    """Per-frame errors of estimated attitudes, arcsec."""

    cross_boresight_arcsec: NDArray[np.float64]
    about_boresight_arcsec: NDArray[np.float64]
    ape_arcsec: NDArray[np.float64]


def attitude_errors(true: Rotation, estimated: Rotation) -> AttitudeErrors:
    """The section 6.1 errors of `estimated` against `true` (ICRS -> camera), frame by frame."""
    b = true.as_matrix().reshape(-1, 3, 3)
    b_hat = estimated.as_matrix().reshape(-1, 3, 3)
    axes = angle_between(b, b_hat) * ARCSEC_PER_RAD  # (N, 3): b1, b2, b3
    ape = (estimated * true.inv()).magnitude() * ARCSEC_PER_RAD
    return AttitudeErrors(
        cross_boresight_arcsec=axes[:, 2],
        about_boresight_arcsec=axes[:, :2].mean(axis=1),
        ape_arcsec=np.atleast_1d(ape),
    )


@dataclass(frozen=True)
class FrameScore:
    """One frame's attitude result; the errors are NaN when the frame was not solved."""

    solved: bool
    cross_boresight_arcsec: float = math.nan
    about_boresight_arcsec: float = math.nan
    ape_arcsec: float = math.nan

    @classmethod
    def from_dict(cls, logged: dict | None) -> FrameScore:
        """The score as_dict wrote (None or a frame without one: unsolved)."""
        if not logged or not logged.get("solved"):
            return cls(solved=False)
        return cls(
            True,
            logged["cross_boresight_arcsec"],
            logged["about_boresight_arcsec"],
            logged.get("ape_arcsec", math.nan),
        )

    def as_dict(self) -> dict[str, bool | float | None]:
        """JSON form: the errors None when unsolved."""
        errors = {
            "cross_boresight_arcsec": self.cross_boresight_arcsec,
            "about_boresight_arcsec": self.about_boresight_arcsec,
            "ape_arcsec": self.ape_arcsec,
        }
        return {"solved": self.solved} | {
            key: (value if self.solved else None) for key, value in errors.items()
        }


def frame_score(true: Rotation, estimated: Rotation | None) -> FrameScore:
    """The score of one frame: its errors, or unsolved when there is no estimate."""
    if estimated is None:
        return FrameScore(solved=False)
    errors = attitude_errors(true, estimated)
    return FrameScore(
        solved=True,
        cross_boresight_arcsec=float(errors.cross_boresight_arcsec[0]),
        about_boresight_arcsec=float(errors.about_boresight_arcsec[0]),
        ape_arcsec=float(errors.ape_arcsec[0]),
    )


def attitude_summary(scores: Sequence[FrameScore]) -> dict:
    """The campaign's `attitude` summary: frames, solved_pct (of all frames), ape_over_300_pct
    (of the solved frames, as the paper counts its 1.03 % among the 972 solved), and the cross-
    and about-boresight errors' p50, p95, p99 and max over the solved frames (None if none)."""
    solved = [score for score in scores if score.solved]
    cross = np.array([score.cross_boresight_arcsec for score in solved])
    about = np.array([score.about_boresight_arcsec for score in solved])
    ape = np.array([score.ape_arcsec for score in solved])
    return {
        "frames": len(scores),
        "solved_pct": 100.0 * len(solved) / len(scores) if scores else 0.0,
        "ape_over_300_pct": 100.0 * float(np.mean(ape > APE_LIMIT_ARCSEC)) if solved else None,
        "cross_boresight_arcsec": _percentiles(cross),
        "about_boresight_arcsec": _percentiles(about),
    }


def _percentiles(values: NDArray[np.float64]) -> dict[str, float] | None:
    if values.size == 0:
        return None
    p = np.percentile(values, SUMMARY_PERCENTILES)
    return {f"p{q}": float(v) for q, v in zip(SUMMARY_PERCENTILES, p, strict=True)} | {
        "max": float(values.max())
    }
