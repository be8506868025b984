"""The calibration health check: a quick validation on never-seen targets before a HIL run.

A calibration can match its bench by name and still not fit it (a stage knocked, a lens moved, a
calibration of another simulated seed allowed on purpose). Before a campaign, a few dozen
never-seen targets are compensated with the sub-pixel split, shown and measured (section 5.3);
the check fails when their p99 error exceeds `max_ratio` times the calibration's own residual
p99 (never less than `floor_arcsec`), or when fewer than 80 % of the targets are found.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from hardware.base import Bench
from retina_gui.core.calibration.acquisition import Progress
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.validation import MIN_POINTS, validate_bench
from retina_gui.core.errors import RetinaError

HEALTH_POINTS = 60
HEALTH_RATIO = 3.0
HEALTH_FLOOR_ARCSEC = 1.0
HEALTH_SEED = 9_001  # targets away from the validation's default layout (seed 1)
MIN_MATCHED_FRACTION = 0.8  # fewer targets found than this fraction fails the check


class CalibrationHealthError(RetinaError):
    """The calibration does not fit the bench it is about to be used on."""


@dataclass(frozen=True)
class HealthCheck:
    """What the check measured, the limit it applied and its verdict."""

    points: int
    p99_arcsec: float | None  # None when the targets could not be matched
    limit_arcsec: float
    ok: bool
    message: str

    def as_dict(self) -> dict:
        return {
            "points": self.points,
            "p99_arcsec": self.p99_arcsec,
            "limit_arcsec": self.limit_arcsec,
            "ok": self.ok,
            "message": self.message,
        }


def health_limit_arcsec(
    calibration: Calibration,
    max_ratio: float = HEALTH_RATIO,
    floor_arcsec: float = HEALTH_FLOOR_ARCSEC,
) -> float:
    """max_ratio times the calibration's residual p99, at least floor_arcsec."""
    if not max_ratio > 0:
        raise RetinaError(f"the health check's ratio must be positive, got {max_ratio}")
    residual = calibration.statistics.get("residual_arcsec", {}).get("p99")
    if not isinstance(residual, int | float) or not residual > 0:
        raise RetinaError(
            "the calibration records no residual p99 to compare with: recalibrate this bench"
        )
    return max(max_ratio * float(residual), floor_arcsec)


def check_health(
    bench: Bench,
    calibration: Calibration,
    n_points: int = HEALTH_POINTS,
    max_ratio: float = HEALTH_RATIO,
    floor_arcsec: float = HEALTH_FLOOR_ARCSEC,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> HealthCheck:
    """Validate the calibration on `n_points` never-seen sub-pixel targets through the bench."""
    if n_points < MIN_POINTS:
        raise RetinaError(f"the health check needs at least {MIN_POINTS} points, got {n_points}")
    limit = health_limit_arcsec(calibration, max_ratio, floor_arcsec)
    try:
        run = validate_bench(
            bench,
            calibration,
            "subpixel",
            n_points,
            seed=HEALTH_SEED,
            progress=progress,
            cancel=cancel,
        )
    except RetinaError as error:
        return HealthCheck(
            n_points, None, limit, False, f"calibration health check failed: {error}"
        )
    matched, unmatched = len(run.error_arcsec), int(run.statistics["unmatched_targets"])
    p99 = float(run.statistics["error_arcsec"]["p99"])
    ok = p99 <= limit and matched >= MIN_MATCHED_FRACTION * (matched + unmatched)
    verdict = "passed" if ok else "failed"
    message = (
        f"calibration health check {verdict}: {matched} never-seen targets matched "
        f"({unmatched} not), p99 {p99:.2f}″ against a limit of {limit:.2f}″"
    )
    if not ok:
        message += " (the calibration does not fit this bench: recalibrate it)"
    return HealthCheck(matched, p99, limit, ok, message)
