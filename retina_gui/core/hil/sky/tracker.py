"""The reference star tracker (paper section 6.1): lost-in-space identification of centroids
against the catalogue, then the attitude by Wahba's problem. It is the evaluation when the user
brings no algorithm, built from the catalogue and the calibrated camera model only.

Centroids -> camera LoS through the camera model -> triangles of the brightest centroids, each
side looked up in the catalogue's inter-star angle table (sorted, searched by bisection: the
k-vector's lookup) -> star triples consistent on all three sides and in handedness -> each
candidate's 3-star attitude voted for by the centroids it brings onto catalogue stars (the
consensus of RANSAC) -> Wahba's problem (by SVD) over every match, matched again, refined.
Given each centroid's noise, the last solution weighs the stars by their inverse variance: that
noise plus a floor common to the frame (what no centroid's noise explains: the facility's own
error), estimated from the fit's residuals as a variance component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.projection import ARCSEC_PER_RAD, as_points, camera_los
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky.catalogue import StarCatalogue
from retina_gui.core.hil.sky.field import sensor_diagonal_rad
from retina_gui.core.hil.sky.geometry import angle_between, chord

PAIR_SIGMAS = 4.0  # an inter-star angle matches the table within this many of its sigmas
FIRST_MATCH_FACTOR = 3.0  # a 3-star attitude matches within this many match radii
REFINEMENTS = 3
VARIANCE_ROUNDS = 2  # weighted solutions, each re-estimating the frame's error floor


@dataclass(frozen=True)
class TrackerSolution:
    """One frame's result: the attitude (ICRS -> camera) when solved, the catalogue id of each
    centroid (-1 unmatched), and the RMS angle between matched centroids and their stars."""

    solved: bool
    attitude: Rotation | None
    matched_ids: NDArray[np.int64]
    n_matched: int
    residual_arcsec: float


class StarTracker:
    """Lost-in-space star tracker over a catalogue, seen through one calibrated camera.

    centroid_sigma_px: the centroids' accuracy (1 sigma per axis), from which the angle tolerance
    of the pattern lookup and the match radius follow; brightest: how many of the brightest
    centroids form the triangles; min_matches: fewer matched stars leave the frame unsolved.
    fov_deg: the widest inter-star angle in the pattern table (default the sensor's diagonal);
    max_candidates: the star triples of one triangle that are voted on, at most.
    """

    def __init__(
        self,
        catalogue: StarCatalogue,
        intrinsics: CameraIntrinsics,
        fov_deg: float | None = None,
        centroid_sigma_px: float = 0.3,
        brightest: int = 12,
        min_matches: int = 5,
        max_candidates: int = 50,
    ) -> None:
        if len(catalogue) < 3:
            raise RetinaError(f"the catalogue {catalogue.source} has fewer than 3 stars")
        if not centroid_sigma_px > 0 or brightest < 3 or min_matches < 4:
            raise RetinaError(
                f"centroid sigma {centroid_sigma_px} px must be > 0, brightest {brightest} >= 3 "
                f"and min_matches {min_matches} >= 4"
            )
        self.catalogue = catalogue
        self.intrinsics = intrinsics
        self.brightest = brightest
        self.min_matches = min_matches
        self.max_candidates = max_candidates
        k = np.asarray(intrinsics.camera_matrix, dtype=float)
        self.ifov_rad = ifov_rad = 1 / min(k[0, 0], k[1, 1])
        self.pair_tolerance_rad = PAIR_SIGMAS * np.sqrt(2) * centroid_sigma_px * ifov_rad
        self.match_radius_rad = max(1.0, 4 * centroid_sigma_px) * ifov_rad
        widest = sensor_diagonal_rad(intrinsics) if fov_deg is None else np.radians(fov_deg)
        reach = float(chord(widest + self.pair_tolerance_rad))
        pairs = catalogue.tree.query_pairs(reach, output_type="ndarray")
        v = catalogue.vectors
        angles = 2 * np.arcsin(np.linalg.norm(v[pairs[:, 0]] - v[pairs[:, 1]], axis=1) / 2)
        order = np.argsort(angles)
        self.pair_angles = angles[order]
        self.pairs = pairs[order].astype(np.int64)

    def solve(
        self,
        centroids_px: ArrayLike,
        brightness: ArrayLike | None = None,
        sigma_px: ArrayLike | None = None,
    ) -> TrackerSolution:
        """Identify the centroids (camera pixels, distorted) and solve the attitude; `brightness`
        orders them (None: brightest first as given); `sigma_px`, each centroid's noise (1 sigma
        per axis, NaN unknown), weighs the final solution (None: all alike)."""
        xy = np.asarray(centroids_px, dtype=float)
        xy = as_points(xy, "centroids") if xy.size else np.zeros((0, 2))
        unsolved = TrackerSolution(False, None, np.full(len(xy), -1, np.int64), 0, float("nan"))
        noise = None
        if sigma_px is not None:
            noise = np.asarray(sigma_px, dtype=float).ravel()
            if noise.shape != (len(xy),) or np.any(noise[np.isfinite(noise)] < 0):
                raise RetinaError(
                    f"{noise.size} centroid sigmas for {len(xy)} centroids: give one >= 0 each "
                    "(NaN where unknown)"
                )
        if len(xy) < self.min_matches:
            return unsolved
        los = np.column_stack([camera_los(xy, self.intrinsics), np.ones(len(xy))])
        cam = los / np.linalg.norm(los, axis=1, keepdims=True)
        order = np.arange(len(xy))
        if brightness is not None:
            brightness = np.asarray(brightness, dtype=float).ravel()
            if brightness.shape != (len(xy),):
                raise RetinaError(
                    f"{len(brightness)} brightnesses for {len(xy)} centroids: give one each"
                )
            order = np.argsort(-brightness, kind="stable")
        bright = order[: self.brightest]
        for triangle in _triangles(len(bright)):
            triple = bright[list(triangle)]
            stars = self._candidates(cam[triple])
            if not len(stars):
                continue
            # vote: every candidate's 3-star attitude, scored by the centroids it brings onto a star
            attitudes = wahba(cam[triple][None], self.catalogue.vectors[stars])
            votes = self._votes(attitudes, cam, FIRST_MATCH_FACTOR * self.match_radius_rad)
            best = int(np.argmax(votes))
            if votes[best] < self.min_matches:
                continue
            found = self._refine(attitudes[best], cam, noise)
            if found is not None:
                return found
        return unsolved

    def _candidates(self, c: NDArray[np.float64]) -> NDArray[np.int64]:
        """Catalogue star triples (M, 3) whose three inter-star angles and handedness match the
        centroid triangle `c` (3 unit vectors)."""
        cosines = c @ c.T
        angles = np.arccos(np.clip(cosines[[0, 0, 1], [1, 2, 2]], -1, 1))  # sides 01, 02, 12
        if angles.min() < 4 * self.pair_tolerance_rad:  # a side too short to tell stars apart
            return np.zeros((0, 3), np.int64)
        (a1, b), (a2, cc) = self._side(angles[0]), self._side(angles[1])
        # join sides 01 and 02 on their first star: keep the first stars both sides hold, then
        # pair them up by sorting; keep triples whose side 12 and handedness match
        held = np.zeros(len(self.catalogue), bool)
        held[a2] = True
        a1, b = a1[held[a1]], b[held[a1]]
        held[:] = False
        held[a1] = True
        a2, cc = a2[held[a2]], cc[held[a2]]
        by_first = np.argsort(a2, kind="stable")
        a2, cc = a2[by_first], cc[by_first]
        start, stop = np.searchsorted(a2, a1, "left"), np.searchsorted(a2, a1, "right")
        counts = stop - start
        rows = np.repeat(np.arange(len(a1)), counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        triples = np.column_stack([a1[rows], b[rows], cc[start[rows] + within]])
        v = self.catalogue.vectors[triples]
        third = np.einsum("ij,ij->i", v[:, 1], v[:, 2])
        lo, hi = (
            np.cos(angles[2] + self.pair_tolerance_rad),
            np.cos(angles[2] - self.pair_tolerance_rad),
        )
        agree = (third >= lo) & (third <= hi)
        triples, v = triples[agree], v[agree]
        handedness = np.linalg.det(c)
        if abs(handedness) > angles.max() * self.pair_tolerance_rad:
            triples = triples[
                np.sign(triple_product(v[:, 0], v[:, 1], v[:, 2])) == np.sign(handedness)
            ]
        return triples[: self.max_candidates]

    def _side(self, angle: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Both orientations (first, second) of the catalogue pairs `angle` apart, in tolerance."""
        lo, hi = np.searchsorted(
            self.pair_angles, [angle - self.pair_tolerance_rad, angle + self.pair_tolerance_rad]
        )
        p, q = self.pairs[lo:hi, 0], self.pairs[lo:hi, 1]
        return np.concatenate([p, q]), np.concatenate([q, p])

    def _votes(
        self, attitudes: NDArray[np.float64], cam: NDArray[np.float64], radius_rad: float
    ) -> NDArray[np.int64]:
        """How many centroids land within `radius_rad` of a catalogue star, per attitude."""
        icrs = np.einsum("mji,nj->mni", attitudes, cam)  # [BN]^T c for every attitude
        distance, _ = self.catalogue.tree.query(
            icrs.reshape(-1, 3), distance_upper_bound=float(chord(radius_rad))
        )
        return np.isfinite(distance).reshape(len(attitudes), -1).sum(axis=1)

    def _match(
        self, attitude: NDArray[np.float64], cam: NDArray[np.float64], radius_rad: float
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(centroid, catalogue row) pairs within `radius_rad` at `attitude`, one to one: each
        centroid's nearest star, a star claimed twice kept by its nearest centroid."""
        distance, row = self.catalogue.tree.query(
            cam @ attitude, distance_upper_bound=float(chord(radius_rad))
        )
        centroid = np.flatnonzero(np.isfinite(distance))
        closest = centroid[np.argsort(distance[centroid], kind="stable")]
        _, first = np.unique(row[closest], return_index=True)
        keep = np.sort(closest[first])
        return keep, row[keep]

    def _refine(
        self,
        attitude: NDArray[np.float64],
        cam: NDArray[np.float64],
        noise_px: NDArray[np.float64] | None,
    ) -> TrackerSolution | None:
        """Refine a voted attitude by Wahba over its matches, matched again; None when fewer than
        min_matches stars agree."""
        centroids, rows = self._match(attitude, cam, FIRST_MATCH_FACTOR * self.match_radius_rad)
        for _ in range(REFINEMENTS):
            if len(centroids) < self.min_matches:
                return None
            attitude = wahba(cam[centroids], self.catalogue.vectors[rows])
            centroids, rows = self._match(attitude, cam, self.match_radius_rad)
        if len(centroids) < self.min_matches:
            return None
        c, v = cam[centroids], self.catalogue.vectors[rows]
        attitude = wahba(c, v)
        if noise_px is not None:
            attitude = self._weighted(attitude, c, v, noise_px[centroids])
        residual = angle_between(c, v @ attitude.T)
        ids = np.full(len(cam), -1, np.int64)
        ids[centroids] = self.catalogue.ids[rows]
        return TrackerSolution(
            solved=True,
            attitude=Rotation.from_matrix(attitude),
            matched_ids=ids,
            n_matched=len(centroids),
            residual_arcsec=float(np.sqrt(np.mean(residual**2)) * ARCSEC_PER_RAD),
        )

    def _weighted(
        self,
        attitude: NDArray[np.float64],
        c: NDArray[np.float64],
        v: NDArray[np.float64],
        noise_px: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Wahba weighted by 1 / (noise^2 + floor^2), the floor re-estimated from each solution's
        residuals (per axis, px): floor^2 = mean(residual^2 - noise^2), at least 0."""
        known = np.isfinite(noise_px)
        if not known.any():
            return attitude
        noise2 = np.where(known, noise_px, np.median(noise_px[known])) ** 2
        for _ in range(VARIANCE_ROUNDS):
            residual2 = (angle_between(c, v @ attitude.T) / self.ifov_rad) ** 2 / 2
            floor2 = max(float(np.mean(residual2 - noise2)), 0.0)
            attitude = wahba(c, v, 1 / np.maximum(noise2 + floor2, 1e-12))
        return attitude


def triple_product(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> NDArray[np.float64]:
    """a . (b x c) row by row: the handedness of star triangles."""
    return (
        a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1])
        + a[:, 1] * (b[:, 2] * c[:, 0] - b[:, 0] * c[:, 2])
        + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    )


def wahba(
    camera: NDArray[np.float64],
    catalogue: NDArray[np.float64],
    weights: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """[BN] minimising sum w_i |c_i - [BN] v_i|^2 (Wahba's problem, by SVD), batched over leading
    axes: camera (..., n, 3) against catalogue (..., n, 3), weights (n,) (None: all 1)."""
    if weights is not None:
        camera = camera * weights[:, None]
    b = np.einsum("...ni,...nj->...ij", camera, catalogue)
    u, _, vt = np.linalg.svd(b)
    d = np.ones(b.shape[:-1])
    d[..., 2] = np.linalg.det(u) * np.linalg.det(vt)
    return np.einsum("...ij,...j,...jk->...ik", u, d, vt)


def _triangles(n: int) -> list[tuple[int, int, int]]:
    """Triangles (i < j < k) of the n brightest in Mortari's pyramid order, which changes all
    three stars quickly so that one false star does not hold up the search."""
    return [
        (i, i + dj, i + dj + dk)
        for dj in range(1, n - 1)
        for dk in range(1, n - dj)
        for i in range(n - dj - dk)
    ]
