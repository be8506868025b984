"""The facility error model D: l_s -> l_f,d and its inverse D^-1 (paper section 5.2).

Each direction is a bivariate polynomial of total degree N in normalised coordinates (a Legendre
basis over the data's bounding box, so the least squares stay well conditioned at any degree),
linear in its coefficients and fitted by linear least squares, optionally with robust iteratively
reweighted least squares (Huber or Tukey). A homography model is kept for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.polynomial import legendre
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.calibration.projection import as_points
from retina_gui.core.calibration.statistics import angular_error_arcsec
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields

Robust = Literal["huber", "tukey"] | None
ROBUST_CHOICES = ("huber", "tukey")
# thresholds on the 2-D residual norm, in units of the per-axis noise sigma
HUBER_K = 2.5
TUKEY_C = 4.685
RAYLEIGH_MEDIAN = np.sqrt(2 * np.log(2))  # median of |r| / sigma for a 2-D Gaussian residual
EVAL_CHUNK = 262_144
DEGREE_TOLERANCE = 0.03  # a higher degree must beat a lower one by 3 % to be chosen
DEGREES = range(1, 8)  # the degrees a calibration offers for D and D^-1 (the wizard's, the CLI's)


def term_exponents(degree: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Exponents (i, j) of the terms P_i(x) P_j(y) with i + j <= degree."""
    i, j = np.meshgrid(np.arange(degree + 1), np.arange(degree + 1), indexing="ij")
    keep = (i + j) <= degree
    return i[keep], j[keep]


def n_terms(degree: int) -> int:
    return (degree + 1) * (degree + 2) // 2


@dataclass(frozen=True)
class Polynomial2D:
    """x' = sum c_ij P_i(xn) P_j(yn), xn = (x - centre) / scale: a map of the plane into itself."""

    degree: int
    centre: NDArray[np.float64]
    scale: NDArray[np.float64]
    coefficients: NDArray[np.float64]  # (n_terms, 2), terms ordered as term_exponents(degree)

    def _normalise(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return (xy - self.centre) / self.scale

    def design_matrix(self, xy: ArrayLike) -> NDArray[np.float64]:
        xn = self._normalise(as_points(xy))
        vander = legendre.legvander2d(xn[:, 0], xn[:, 1], [self.degree, self.degree])
        i, j = term_exponents(self.degree)
        return vander[:, i * (self.degree + 1) + j]

    def __call__(self, xy: ArrayLike) -> NDArray[np.float64]:
        xn = self._normalise(as_points(xy))
        i, j = term_exponents(self.degree)
        grid = np.zeros((self.degree + 1, self.degree + 1, 2))
        grid[i, j] = self.coefficients
        out = np.empty_like(xn)
        for start in range(0, len(xn), EVAL_CHUNK):  # bounded memory for whole-frame maps
            part = xn[start : start + EVAL_CHUNK]
            for axis in range(2):
                out[start : start + EVAL_CHUNK, axis] = legendre.legval2d(
                    part[:, 0], part[:, 1], grid[:, :, axis]
                )
        return out

    def on_grid(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """The map on the tensor grid x (nx,) by y (ny,), as (ny, nx, 2): two small products
        of 1-D Legendre Vandermonde matrices instead of nx * ny evaluations."""
        xn = (np.asarray(x, dtype=float) - self.centre[0]) / self.scale[0]
        yn = (np.asarray(y, dtype=float) - self.centre[1]) / self.scale[1]
        vx, vy = legendre.legvander(xn, self.degree), legendre.legvander(yn, self.degree)
        i, j = term_exponents(self.degree)
        grid = np.zeros((self.degree + 1, self.degree + 1, 2))
        grid[i, j] = self.coefficients
        return np.stack([vy @ grid[:, :, axis].T @ vx.T for axis in range(2)], axis=-1)

    def to_dict(self) -> dict:
        return {
            "basis": "legendre",
            "degree": self.degree,
            "centre": self.centre.tolist(),
            "scale": self.scale.tolist(),
            "coefficients": self.coefficients.tolist(),
        }

    @classmethod
    def from_dict(
        cls, data: Any, path: Path | str = "<polynomial>", where: str = ""
    ) -> Polynomial2D:
        """The polynomial `to_dict` wrote (read from `path` at key `where`), checked."""
        fields = Fields(Path(path), where, data, "recalibrate")
        fields.get("basis", str, check=lambda b: None if b == "legendre" else "must be 'legendre'")
        degree = fields.get("degree", int, check=_degree_problem)
        centre = fields.array("centre", (2,))
        scale = fields.array("scale", (2,), positive=True)
        coefficients = fields.array("coefficients", (n_terms(degree), 2))
        fields.done()
        return cls(degree, centre, scale, coefficients)


def _degree_problem(degree: int) -> str | None:
    return None if degree in DEGREES else f"must be one of {DEGREES.start}..{DEGREES.stop - 1}"


def robust_weights(residual_norm: NDArray[np.float64], robust: Robust) -> NDArray[np.float64]:
    """IRLS weights from 2-D residual norms, the noise scale from their median."""
    sigma = np.median(residual_norm) / RAYLEIGH_MEDIAN
    if sigma == 0:
        return np.ones_like(residual_norm)
    u = residual_norm / sigma
    if robust == "huber":
        return np.where(u <= HUBER_K, 1.0, HUBER_K / np.maximum(u, 1e-300))
    return np.where(u < TUKEY_C, (1 - (u / TUKEY_C) ** 2) ** 2, 0.0)


def check_degree(degree: object) -> int:
    """A polynomial degree of D and D^-1: an integer of DEGREES, or RetinaError naming them."""
    if (
        isinstance(degree, bool)
        or not isinstance(degree, int | np.integer)
        or int(degree) not in DEGREES
    ):
        raise RetinaError(
            f"polynomial degree must be an integer from {DEGREES.start} to {DEGREES.stop - 1} "
            f"(higher degrees fit the noise, not the optics), got {degree!r}"
        )
    return int(degree)


def fit_polynomial(
    xy_in: ArrayLike,
    xy_out: ArrayLike,
    degree: int,
    robust: Robust = None,
    max_iterations: int = 30,
) -> tuple[Polynomial2D, NDArray[np.float64]]:
    """Least-squares fit of xy_out = P(xy_in); returns the map and the final per-point weights."""
    xy_in, xy_out = as_points(xy_in, "fit inputs"), as_points(xy_out, "fit outputs")
    if len(xy_in) != len(xy_out):
        raise RetinaError(f"fit needs matched pairs: {len(xy_in)} inputs, {len(xy_out)} outputs")
    if not isinstance(degree, int | np.integer) or degree < 1:
        raise RetinaError(f"polynomial degree must be an integer >= 1, got {degree!r}")
    if robust is not None and robust not in ROBUST_CHOICES:
        raise RetinaError(f"robust must be one of {ROBUST_CHOICES} or None, got {robust!r}")
    needed = 2 * n_terms(degree)
    if len(xy_in) < needed:
        raise RetinaError(
            f"a degree-{degree} polynomial needs at least {needed} points, got {len(xy_in)}; "
            "lower the degree or acquire more calibration dots"
        )
    low, high = xy_in.min(axis=0), xy_in.max(axis=0)
    scale = (high - low) / 2
    if np.any(scale <= 0):
        raise RetinaError("fit inputs are collinear along one axis; the dots must cover an area")
    shell = Polynomial2D(int(degree), (high + low) / 2, scale, np.zeros((n_terms(degree), 2)))
    design = shell.design_matrix(xy_in)
    weights = np.ones(len(xy_in))
    for _ in range(max_iterations if robust else 1):
        root = np.sqrt(weights)[:, None]
        coefficients, *_ = np.linalg.lstsq(design * root, xy_out * root, rcond=None)
        if robust is None:
            break
        residual = np.linalg.norm(xy_out - design @ coefficients, axis=1)
        new_weights = robust_weights(residual, robust)
        converged = np.max(np.abs(new_weights - weights)) < 1e-3
        weights = new_weights
        if converged:
            break
    fitted = Polynomial2D(shell.degree, shell.centre, shell.scale, coefficients)
    return fitted, weights


@dataclass(frozen=True)
class PolynomialErrorModel:
    """D (screen LoS -> distorted camera LoS) and D^-1, each its own fitted polynomial."""

    forward_map: Polynomial2D
    inverse_map: Polynomial2D

    kind = "polynomial"

    @property
    def degree(self) -> int:
        return self.forward_map.degree

    def forward(self, los_screen: ArrayLike) -> NDArray[np.float64]:
        """l_f,d = D(l_s)."""
        return self.forward_map(los_screen)

    def inverse(self, los_camera: ArrayLike) -> NDArray[np.float64]:
        """l_s = D^-1(l_f,d)."""
        return self.inverse_map(los_camera)

    def forward_on_grid(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """D on the tensor grid of screen LoS components x (nx,) and y (ny,): (ny, nx, 2)."""
        return self.forward_map.on_grid(x, y)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "forward": self.forward_map.to_dict(),
            "inverse": self.inverse_map.to_dict(),
        }


@dataclass(frozen=True)
class HomographyErrorModel:
    """D as a plane homography of LoSes (no distortion terms), for comparison."""

    matrix: NDArray[np.float64]  # 3x3, screen LoS -> camera LoS

    kind = "homography"
    degree = 1

    def forward(self, los_screen: ArrayLike) -> NDArray[np.float64]:
        points = as_points(los_screen, "screen LoS").reshape(-1, 1, 2)
        return cv2.perspectiveTransform(points, self.matrix).reshape(-1, 2)

    def inverse(self, los_camera: ArrayLike) -> NDArray[np.float64]:
        points = as_points(los_camera, "camera LoS").reshape(-1, 1, 2)
        return cv2.perspectiveTransform(points, np.linalg.inv(self.matrix)).reshape(-1, 2)

    def forward_on_grid(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """D on the tensor grid of screen LoS components x (nx,) and y (ny,): (ny, nx, 2)."""
        gx, gy = np.meshgrid(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        flat = self.forward(np.column_stack([gx.ravel(), gy.ravel()]))
        return flat.reshape(gx.shape + (2,))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "matrix": self.matrix.tolist()}


ErrorModel = PolynomialErrorModel | HomographyErrorModel


def fit_error_model(
    los_screen: ArrayLike, los_camera: ArrayLike, degree: int, robust: Robust = None
) -> tuple[PolynomialErrorModel, NDArray[np.float64]]:
    """Fit D and D^-1 on matched LoS pairs (section 5.2 eqs. for beta and gamma).

    The returned weights are those of the inverse fit (1 everywhere without robust fitting).
    """
    forward, _ = fit_polynomial(los_screen, los_camera, degree, robust)
    inverse, weights = fit_polynomial(los_camera, los_screen, degree, robust)
    return PolynomialErrorModel(forward, inverse), weights


def fit_homography_model(los_screen: ArrayLike, los_camera: ArrayLike) -> HomographyErrorModel:
    """Least-squares homography of the LoS pairs (all points, no RANSAC: they are associated)."""
    src = as_points(los_screen, "screen LoS")
    dst = as_points(los_camera, "camera LoS")
    if len(src) < 4 or len(src) != len(dst):
        raise RetinaError(f"a homography needs >= 4 matched pairs, got {len(src)} and {len(dst)}")
    matrix, _ = cv2.findHomography(src, dst, 0)
    if matrix is None:
        raise RetinaError("the LoS pairs are degenerate (collinear); no homography fits them")
    return HomographyErrorModel(matrix)


UNKNOWN_KIND = "unknown error model kind; expected 'polynomial' or 'homography'"


def error_model_from_dict(data: Any, path: Path | str = "<model>", where: str = "") -> ErrorModel:
    """Rebuild a model written by `to_dict` (read from `path` at key `where`); RetinaError
    naming the key on an unknown kind or bad content."""
    fields = Fields(Path(path), where, data, "recalibrate")
    kinds = (PolynomialErrorModel.kind, HomographyErrorModel.kind)
    kind = fields.get("kind", str, check=lambda k: None if k in kinds else UNKNOWN_KIND)
    if kind == PolynomialErrorModel.kind:
        forward, inverse = fields.table("forward"), fields.table("inverse")
        model: ErrorModel = PolynomialErrorModel(
            Polynomial2D.from_dict(forward.data, path, forward.where),
            Polynomial2D.from_dict(inverse.data, path, inverse.where),
        )
    else:
        matrix = fields.array("matrix", (3, 3))
        if not np.linalg.cond(matrix) < 1e12:
            raise fields.bad_value("matrix", "the homography must be invertible")
        model = HomographyErrorModel(matrix)
    fields.done()
    return model


def select_degree(
    los_screen: ArrayLike,
    los_camera: ArrayLike,
    degrees: range = DEGREES,
    folds: int = 5,
    robust: Robust = None,
    seed: int = 0,
) -> tuple[int, dict[int, float]]:
    """The degree of D^-1 by k-fold held-out RMS angular error (arcsec), and every RMS tried.

    The lowest degree whose held-out error is within DEGREE_TOLERANCE of the best one wins.
    """
    los_screen = as_points(los_screen, "screen LoS")
    los_camera = as_points(los_camera, "camera LoS")
    fold_of = np.random.default_rng(seed).permutation(len(los_screen)) % folds
    held_out_rms = {}
    for degree in degrees:
        if (folds - 1) * len(los_screen) / folds < 2 * n_terms(degree):
            break
        squared = []
        for fold in range(folds):
            train, test = fold_of != fold, fold_of == fold
            inverse, _ = fit_polynomial(los_camera[train], los_screen[train], degree, robust)
            squared.append(angular_error_arcsec(inverse(los_camera[test]), los_screen[test]) ** 2)
        held_out_rms[degree] = float(np.sqrt(np.mean(np.concatenate(squared))))
    if not held_out_rms:
        raise RetinaError(f"too few points ({len(los_screen)}) to select a degree; acquire more")
    best = min(held_out_rms.values())
    chosen = min(d for d, rms in held_out_rms.items() if rms <= (1 + DEGREE_TOLERANCE) * best)
    return chosen, held_out_rms
