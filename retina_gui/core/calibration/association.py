"""Association of predicted dots with detected spots, robust to large initial errors.

The nominal (paraxial) prediction may be off by a large shift, a degree of rotation and several
per cent of scale. Steps: (1) the shift by voting over dot-to-spot offsets near the frame centre
(the patterns are jittered, so the vote has one peak); (2) growing discs: mutual nearest
neighbours (cKDTree) inside a gate, a RANSAC homography (OpenCV), a wider disc; (3) a quintic
polynomial on the inliers and a tight final gate. Dots and spots left unmatched are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from retina_gui.core.calibration.error_model import RAYLEIGH_MEDIAN, fit_polynomial, n_terms
from retina_gui.core.calibration.projection import as_points
from retina_gui.core.errors import RetinaError

VOTE_DOTS = 80  # dots nearest the frame centre that vote for the initial shift
DESCRIPTOR_TOLERANCE = 0.1  # neighbour vectors agree within this fraction of the spacing
SHIFT_CANDIDATES = 8  # voted shifts checked by RANSAC
FINAL_DEGREE = 5
GATE_SIGMAS = 6.0  # final gate in sigmas of the residual scatter, within MIN_GATE_PX..
MIN_GATE_PX = 0.5


@dataclass(frozen=True)
class Association:
    """Matched (dot, spot) index pairs plus everything left unmatched, with the reason."""

    dot_index: NDArray[np.int64]
    spot_index: NDArray[np.int64]
    residual_px: NDArray[np.float64]  # spot minus final prediction, (M, 2)
    unmatched_dots: NDArray[np.int64]  # predicted inside the frame, no spot found
    outside_dots: NDArray[np.int64]  # predicted outside the frame
    unmatched_spots: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.dot_index)


def mutual_nearest(
    predicted: NDArray[np.float64], spots: NDArray[np.float64], gate_px: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Pairs (i, j) where spot j is the nearest spot of dot i and dot i the nearest dot of j."""
    if len(predicted) == 0 or len(spots) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    distance, nearest_spot = cKDTree(spots).query(predicted, distance_upper_bound=gate_px)
    _, nearest_dot = cKDTree(predicted).query(spots)
    dots = np.flatnonzero(np.isfinite(distance))
    spots_of = nearest_spot[dots]
    mutual = nearest_dot[spots_of] == dots
    return dots[mutual], spots_of[mutual]


def _neighbour_vectors(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 2, 2): vectors from each point to its two nearest neighbours, nearest first."""
    _, index = cKDTree(points).query(points, k=3)
    return points[index[:, 1:]] - points[:, None, :]


def _vote_shifts(
    predicted: NDArray[np.float64],
    spots: NDArray[np.float64],
    centre: NDArray,
    bin_px: float,
    max_shift_px: float,
) -> list[NDArray[np.float64]]:
    """The most voted offsets spot - dot (2-D histogram, 2x2-cell peaks) of the central dots.

    `bin_px` is a fifth of the dot spacing.
    """
    voters = np.argsort(np.linalg.norm(predicted - centre, axis=1))[:VOTE_DOTS]
    # only pairs whose two nearest-neighbour vectors agree vote: jitter makes them distinctive
    # while ~1 deg of rotation and ~5 % of scale change them by a few per cent only
    mine, theirs = _neighbour_vectors(predicted)[voters], _neighbour_vectors(spots)
    tolerance = DESCRIPTOR_TOLERANCE * bin_px * 5
    same = np.abs(mine[:, None] - theirs[None, :]).max(axis=(2, 3))
    swapped = np.abs(mine[:, None, ::-1] - theirs[None, :]).max(axis=(2, 3))
    pair_dot, pair_spot = np.nonzero(np.minimum(same, swapped) <= tolerance)
    offsets = spots[pair_spot] - predicted[voters[pair_dot]]
    offsets = offsets[np.all(np.abs(offsets) < max_shift_px, axis=1)]
    if len(offsets) == 0:
        return []
    n = int(np.ceil(2 * max_shift_px / bin_px)) + 1
    cells = np.floor((offsets + max_shift_px) / bin_px).astype(np.int64)
    histogram = np.bincount(cells[:, 1] * n + cells[:, 0], minlength=n * n).reshape(n, n)
    pooled = histogram[:-1, :-1] + histogram[1:, :-1] + histogram[:-1, 1:] + histogram[1:, 1:]
    shifts = []
    for _ in range(SHIFT_CANDIDATES):
        row, col = np.unravel_index(pooled.argmax(), pooled.shape)
        if pooled[row, col] == 0:
            break
        inside = ((cells[:, 0] - col) // 2 == 0) & ((cells[:, 1] - row) // 2 == 0)
        shifts.append(np.median(offsets[inside], axis=0))
        pooled[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3] = 0  # next distinct peak
    return shifts


def _central_homography(
    predicted: NDArray, spots: NDArray, initial: NDArray, near: NDArray, spacing: float
) -> tuple[NDArray, int]:
    """RANSAC homography of the dots `near` the centre from an initial guess, and its inliers."""
    estimate = _apply_homography(initial, predicted[near])
    dots, matched = mutual_nearest(estimate, spots, 0.3 * spacing)
    if len(dots) < 8:
        return initial, 0
    fitted, inliers = cv2.findHomography(
        predicted[near[dots]], spots[matched], cv2.RANSAC, 0.1 * spacing, maxIters=2000
    )
    if fitted is None:
        return initial, 0
    return fitted, int(inliers.sum())


def _apply_homography(matrix: NDArray, points: NDArray) -> NDArray[np.float64]:
    return cv2.perspectiveTransform(points.reshape(-1, 1, 2), matrix).reshape(-1, 2)


def associate(
    predicted_px: ArrayLike,
    spots_px: ArrayLike,
    frame_size: tuple[int, int],
    final_gate_px: float = 2.5,  # the widest final gate
    edge_margin_px: float = 10.0,
) -> Association:
    """Match predicted dot positions (camera px) with detected spots in a (width, height) frame.

    The predictions may be wrong by a shift of several dot spacings, ~1 deg of rotation and ~5 %
    of scale; the patterns must not be periodic (use jittered patterns) for the shift vote.
    """
    predicted = as_points(predicted_px, "predicted dots")
    spots = as_points(spots_px, "spots")
    width, height = frame_size
    if len(predicted) < 8 or len(spots) < 8:
        raise RetinaError(
            f"association needs at least 8 dots and 8 spots, got {len(predicted)} and "
            f"{len(spots)}; check the exposure and that the pattern is on the display"
        )
    spacing = float(np.median(cKDTree(predicted).query(predicted, k=2)[0][:, 1]))
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    max_shift = 0.25 * np.hypot(width, height)
    radius = 4 * spacing
    best_inliers, matrix = -1, np.eye(3)
    for shift in _vote_shifts(predicted, spots, centre, spacing / 5, max_shift):
        # each voted shift is checked by the RANSAC inliers it yields in the central disc
        initial = np.array([[1.0, 0, shift[0]], [0, 1.0, shift[1]], [0, 0, 1.0]])
        near = np.flatnonzero(np.linalg.norm(predicted + shift - centre, axis=1) <= radius)
        fitted, inliers = _central_homography(predicted, spots, initial, near, spacing)
        if inliers > best_inliers:
            best_inliers, matrix = inliers, fitted
    estimate = _apply_homography(matrix, predicted)
    distance_to_centre = np.linalg.norm(estimate - centre, axis=1)
    while radius < distance_to_centre.max():
        radius *= 1.6
        near = np.flatnonzero(distance_to_centre <= radius)
        matrix, _ = _central_homography(predicted, spots, matrix, near, spacing)
    estimate = _apply_homography(matrix, predicted)
    gate = max(0.2 * spacing, final_gate_px)
    for _ in range(2):  # polynomial refinement, then gates from the residual scatter
        dots, matched = mutual_nearest(estimate, spots, gate)
        if len(dots) < 3 * n_terms(FINAL_DEGREE):
            break
        refined, _ = fit_polynomial(predicted[dots], spots[matched], FINAL_DEGREE, robust="tukey")
        estimate = refined(predicted)
        scatter = np.median(np.linalg.norm(spots[matched] - estimate[dots], axis=1))
        gate = float(np.clip(GATE_SIGMAS * scatter / RAYLEIGH_MEDIAN, MIN_GATE_PX, final_gate_px))
    dots, matched = mutual_nearest(estimate, spots, gate)
    if len(dots) < 8:
        raise RetinaError(
            f"only {len(dots)} dots could be associated; the nominal model is too far from the "
            "bench (check the bench profile's optics and the stage positions)"
        )
    inside = (
        (estimate[:, 0] >= edge_margin_px)
        & (estimate[:, 0] <= width - 1 - edge_margin_px)
        & (estimate[:, 1] >= edge_margin_px)
        & (estimate[:, 1] <= height - 1 - edge_margin_px)
    )
    unmatched = np.setdiff1d(np.arange(len(predicted)), dots)
    return Association(
        dot_index=dots,
        spot_index=matched,
        residual_px=spots[matched] - estimate[dots],
        unmatched_dots=unmatched[inside[unmatched]],
        outside_dots=unmatched[~inside[unmatched]],
        unmatched_spots=np.setdiff1d(np.arange(len(spots)), matched),
    )
