"""Calibration and validation dot patterns on the screen (paper section 5.2).

Dots cover the screen region the camera sees. A dense grid (step `step_px`) is split into
`split` x `split` sparse patterns so that spots never blend in the camera, each dot jittered by a
seeded random offset so that no pattern is periodic (the association's shift vote needs it).
Shifted copies of the whole set add density. Validation targets are drawn the same way at
sub-pixel positions and share no pixel with the calibration dots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.projection import (
    ScreenCamera,
    as_points,
    camera_los,
    project_distorted,
)
from retina_gui.core.errors import RetinaError


@dataclass(frozen=True)
class ScreenRegion:
    """An axis-aligned box of screen pixel coordinates, bounds included."""

    x0: float
    y0: float
    x1: float
    y1: float

    def contains(self, xy: NDArray) -> NDArray[np.bool_]:
        return (
            (xy[:, 0] >= self.x0)
            & (xy[:, 0] <= self.x1)
            & (xy[:, 1] >= self.y0)
            & (xy[:, 1] <= self.y1)
        )


@dataclass(frozen=True)
class DotPattern:
    """One displayed pattern: dot positions (screen px; integers for calibration) and their ids."""

    name: str
    dots_px: NDArray[np.float64]  # (N, 2)
    ids: NDArray[np.int64]  # (N,), unique across a pattern set

    def __len__(self) -> int:
        return len(self.dots_px)


def visible_region(
    screen: ScreenCamera, intrinsics: CameraIntrinsics, margin_px: float = 0.0
) -> ScreenRegion:
    """Screen box the camera frame sees under the nominal model (D = identity), within the screen.

    `margin_px` (screen px) shrinks the box on every side.
    """
    w, h = intrinsics.width, intrinsics.height
    edge = np.linspace(0, 1, 64)
    perimeter = np.vstack(
        [
            np.column_stack([edge * (w - 1), np.zeros_like(edge)]),
            np.column_stack([edge * (w - 1), np.full_like(edge, h - 1)]),
            np.column_stack([np.zeros_like(edge), edge * (h - 1)]),
            np.column_stack([np.full_like(edge, w - 1), edge * (h - 1)]),
        ]
    )
    seen = screen.pixels(camera_los(perimeter, intrinsics))
    x0 = max(seen[:, 0].min(), 0.0) + margin_px
    x1 = min(seen[:, 0].max(), screen.width - 1.0) - margin_px
    y0 = max(seen[:, 1].min(), 0.0) + margin_px
    y1 = min(seen[:, 1].max(), screen.height - 1.0) - margin_px
    if x1 <= x0 or y1 <= y0:
        raise RetinaError(
            "the camera sees no part of the screen under the nominal model; check the bench "
            "profile's optics (focal lengths, design FoV) and the camera preset"
        )
    return ScreenRegion(float(x0), float(y0), float(x1), float(y1))


def pixel_keys(xy: NDArray) -> NDArray[np.int64]:
    """One integer per screen pixel (of the rounded positions), for set operations."""
    pixels = np.rint(xy).astype(np.int64)
    return (pixels[:, 1] << 20) + pixels[:, 0]


def jittered_grid(
    region: ScreenRegion, spacing_px: float, jitter_fraction: float, origin: ArrayLike, rng
) -> NDArray[np.float64]:
    """Grid of `spacing_px` through `origin`, each point moved by up to +-jitter * spacing."""
    ox, oy = np.asarray(origin, dtype=float)
    xs = ox + spacing_px * np.arange(
        np.ceil((region.x0 - ox) / spacing_px) - 1, np.floor((region.x1 - ox) / spacing_px) + 2
    )
    ys = oy + spacing_px * np.arange(
        np.ceil((region.y0 - oy) / spacing_px) - 1, np.floor((region.y1 - oy) / spacing_px) + 2
    )
    x, y = np.meshgrid(xs, ys)
    grid = np.column_stack([x.ravel(), y.ravel()])
    grid += rng.uniform(-jitter_fraction, jitter_fraction, grid.shape) * spacing_px
    return grid[region.contains(grid)]


def split_for_spacing(
    step_px: float, min_spacing_camera_px: float, camera_px_per_screen_px: float, jitter: float
) -> int:
    """Fewest sub-grids per axis that keep dots of one pattern min_spacing_camera_px apart."""
    worst_case_px = (1 - 2 * jitter) * step_px * camera_px_per_screen_px
    return max(1, int(np.ceil(min_spacing_camera_px / worst_case_px - 1e-9)))


def calibration_patterns(
    region: ScreenRegion,
    step_px: float = 18.0,
    split: int = 2,
    jitter_fraction: float = 0.2,
    copies: int = 1,
    seed: int = 0,
) -> list[DotPattern]:
    """split^2 x copies sparse patterns of integer screen pixels: a jittered grid of `step_px`.

    Within one pattern dots are at least (1 - 2 jitter) * split * step_px apart.
    """
    if step_px < 2 or split < 1 or copies < 1 or not 0 <= jitter_fraction < 0.5:
        raise RetinaError(
            f"bad pattern parameters step {step_px} px, split {split}, copies {copies}, jitter "
            f"{jitter_fraction}: need step >= 2, split >= 1, copies >= 1, 0 <= jitter < 0.5"
        )
    rng = np.random.default_rng(seed)
    spacing = step_px * split
    patterns, used, next_id = [], np.zeros(0, np.int64), 0
    for copy in range(copies):
        shift = step_px * copy / copies
        for row in range(split):
            for col in range(split):
                origin = (region.x0 + col * step_px + shift, region.y0 + row * step_px + shift)
                grid = jittered_grid(region, spacing, jitter_fraction, origin, rng)
                dots = np.unique(np.rint(grid), axis=0)
                dots = dots[~np.isin(pixel_keys(dots), used)]
                used = np.concatenate([used, pixel_keys(dots)])
                ids = np.arange(next_id, next_id + len(dots))
                next_id += len(dots)
                patterns.append(DotPattern(f"calibration-{copy}-{row}-{col}", dots, ids))
    return patterns


def validation_targets(
    region: ScreenRegion,
    n_points: int,
    spacing_px: float = 36.0,
    jitter_fraction: float = 0.2,
    exclude_px: ArrayLike | None = None,
    seed: int = 1,
) -> list[DotPattern]:
    """Sparse patterns holding `n_points` sub-pixel targets in all, none on an excluded pixel."""
    if n_points < 1:
        raise RetinaError(f"need at least one validation point, got {n_points}")
    rng = np.random.default_rng(seed)
    excluded = np.zeros(0, np.int64)
    if exclude_px is not None:
        excluded = pixel_keys(as_points(exclude_px, "excluded pixels"))
    patterns, total = [], 0
    while total < n_points:
        origin = rng.uniform(0, spacing_px, 2) + [region.x0, region.y0]
        targets = jittered_grid(region, spacing_px, jitter_fraction, origin, rng)
        targets = targets[~np.isin(pixel_keys(targets), excluded)]
        if len(targets) == 0:
            raise RetinaError("the validation region holds no target; widen it")
        take = min(len(targets), n_points - total)
        targets = targets[np.sort(rng.choice(len(targets), take, replace=False))]
        ids = np.arange(total, total + take)
        patterns.append(DotPattern(f"validation-{len(patterns)}", targets, ids))
        total += take
    return patterns


def pattern_frame(
    dots_px: ArrayLike, width: int, height: int, level_dn: int, dtype=np.uint8
) -> NDArray:
    """A display frame with single pixels lit at `level_dn` at the (rounded) dot positions."""
    dots = np.rint(as_points(dots_px, "dots")).astype(np.int64)
    inside = (dots[:, 0] >= 0) & (dots[:, 0] < width) & (dots[:, 1] >= 0) & (dots[:, 1] < height)
    if not inside.all():
        raise RetinaError(f"{(~inside).sum()} dots fall outside the {width}x{height} display")
    frame = np.zeros((height, width), dtype=dtype)
    frame[dots[:, 1], dots[:, 0]] = level_dn
    return frame


def predicted_camera_px(
    dots_px: ArrayLike, screen: ScreenCamera, intrinsics: CameraIntrinsics
) -> NDArray[np.float64]:
    """Where the nominal facility (D = identity) puts screen dots in the camera frame."""
    return project_distorted(screen.los(dots_px), intrinsics)
