"""The twin's own thin-lens optics (its truth model): affine ray-transfer matrices, stage targets.

Rays are (height mm, angle rad) per transverse axis, carried as augmented 3-vectors (y, u, 1) so a
decentred lens is still one matrix. The relay and the collimator are equivalent thin lenses at
their stage positions; the camera is focused at infinity. This module mirrors the paraxial model of
ARCHITECTURE.md (paper section 4.1 with its slips fixed) because hardware must not import the core.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar


def propagation(distance_mm: float) -> np.ndarray:
    """Free propagation over distance_mm."""
    return np.array([[1.0, distance_mm, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def thin_lens(focal_mm: float, decentre_mm: float = 0.0) -> np.ndarray:
    """A thin lens whose axis is offset by decentre_mm: u' = u - (y - decentre) / f."""
    return np.array(
        [[1.0, 0.0, 0.0], [-1.0 / focal_mm, 1.0, decentre_mm / focal_mm], [0.0, 0.0, 1.0]]
    )


def magnification(collimator_focal_mm: float, fov_deg: float, screen_height_mm: float) -> float:
    """Relay magnification M = -2 (f_c / h_s) tan(FoV/2) that fills the FoV (section 4.1)."""
    return -2.0 * collimator_focal_mm / screen_height_mm * np.tan(np.radians(fov_deg) / 2.0)


@dataclass(frozen=True)
class ParaxialLayout:
    """Rail coordinates (mm) of the screen, relay, collimator and camera pupil."""

    screen_mm: float
    relay_mm: float | None
    collimator_mm: float
    camera_mm: float
    magnification: float

    def as_dict(self) -> dict[str, float]:
        roles = {"screen": self.screen_mm, "relay": self.relay_mm, "collimator": self.collimator_mm}
        roles["camera"] = self.camera_mm
        return {role: float(value) for role, value in roles.items() if value is not None}


def paraxial_layout(
    collimator_focal_mm: float,
    relay_focal_mm: float | None,
    fov_deg: float,
    screen_height_mm: float,
    camera_gap_mm: float,
    screen_mm: float = 0.0,
) -> ParaxialLayout:
    """Stage targets: s_sr = f_r (1 - 1/M), s_ri = f_r (1 - M), s_ic = f_c (section 4.1).

    Without a relay the screen sits in the collimator's focal plane and the magnification is +1
    (the collimator alone must then have f_c = h_s / (2 tan(FoV/2))).
    """
    if relay_focal_mm is None:
        collimator = screen_mm + collimator_focal_mm
        return ParaxialLayout(screen_mm, None, collimator, collimator + camera_gap_mm, 1.0)
    m = magnification(collimator_focal_mm, fov_deg, screen_height_mm)
    relay = screen_mm + relay_focal_mm * (1.0 - 1.0 / m)
    collimator = relay + relay_focal_mm * (1.0 - m) + collimator_focal_mm
    return ParaxialLayout(screen_mm, relay, collimator, collimator + camera_gap_mm, m)


def facility_matrices(
    z_first_mm: float,
    lenses: list[tuple[float, float, float]],
    z_pupil_mm: float,
    pupil_decentre_mm: float = 0.0,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Affine transfer matrices from the plane z_first_mm to the camera pupil and to each lens.

    lenses: (rail position mm, focal mm, decentre mm) in light order. The decentres are folded in
    so the matrices give ray heights relative to the pupil centre and to each lens's own axis.
    """
    matrix = np.eye(3)
    z = z_first_mm
    at_lenses = []
    for z_lens, focal, decentre in lenses:
        matrix = propagation(z_lens - z) @ matrix
        at_lens = matrix.copy()
        at_lens[0, 2] -= decentre
        at_lenses.append(at_lens)
        matrix = thin_lens(focal, decentre) @ matrix
        z = z_lens
    matrix = propagation(z_pupil_mm - z) @ matrix
    matrix[0, 2] -= pupil_decentre_mm
    return matrix, at_lenses


def at_object(matrix: np.ndarray, dz_mm: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows (a, b, c) of matrix @ T(-dz): the object moved dz towards the first lens."""
    a, b, c = matrix[0]
    return a, b - a * dz_mm, c


def chief_ray_exit(
    matrix: np.ndarray, y0_mm: np.ndarray, dz_mm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exit angle of the ray from height y0 through the pupil centre, and the bundle's vergence.

    matrix maps the nominal object plane to the pupil; dz_mm moves each object point along the
    axis towards the first lens (a tilted screen). Returns (u_exit rad, vergence 1/mm): the
    vergence du/dy of the bundle at the pupil is zero when the point is imaged at infinity.
    """
    a, b_point, c = at_object(matrix, dz_mm)
    d, e_point, f = at_object(matrix[1:], dz_mm)
    u0 = -(a * y0_mm + c) / b_point
    return d * y0_mm + e_point * u0 + f, e_point / b_point


def exit_to_object_height(matrix: np.ndarray, u_exit: np.ndarray, dz_mm: np.ndarray) -> np.ndarray:
    """Inverse of chief_ray_exit: the object height whose chief ray leaves at u_exit."""
    a, b_point, c = at_object(matrix, dz_mm)
    d, e_point, f = at_object(matrix[1:], dz_mm)
    slope = d - e_point * a / b_point
    return (u_exit - f + e_point * c / b_point) / slope


def ray_heights(
    to_pupil: np.ndarray,
    at_lens: np.ndarray,
    y0_mm: np.ndarray,
    dz_mm: np.ndarray,
    pupil_mm: np.ndarray,
) -> np.ndarray:
    """Heights (N, S) on a lens, from its axis, of the rays from y0 (N,) to pupil heights (S,)."""
    a, b, c = at_object(to_pupil, dz_mm)
    u0 = (pupil_mm[None, :] - (a * y0_mm + c)[:, None]) / np.atleast_1d(b)[:, None]
    la, lb, lc = at_object(at_lens, dz_mm)
    return (la * y0_mm + lc)[:, None] + np.atleast_1d(lb)[:, None] * u0


def optimal_camera_gap_mm(
    collimator_focal_mm: float,
    collimator_radius_mm: float,
    relay: tuple[float, float] | None,
    fov_deg: float,
    pupil_mm: float,
    min_gap_mm: float = 30.0,
    max_gap_mm: float = 300.0,
) -> float:
    """Pupil distance s_cam that minimises max(r_r/R_r, r_c/R_c) for the extremal rays (4.2).

    relay: (distance relay -> collimator mm, relay radius mm) or None. The camera's mount keeps
    it at least min_gap_mm from the collimator.
    """
    half = np.tan(np.radians(fov_deg) / 2.0)
    rays = np.array([[p, s * half] for p in (-pupil_mm / 2, pupil_mm / 2) for s in (-1.0, 1.0)])

    def worst(gap_mm: float) -> float:
        # cast back from the pupil (angles counted along the backward direction)
        y_c = rays[:, 0] + gap_mm * rays[:, 1]
        ratio = np.max(np.abs(y_c)) / collimator_radius_mm
        if relay is not None:
            distance, radius_r = relay
            u_back = rays[:, 1] - y_c / collimator_focal_mm
            ratio = max(ratio, np.max(np.abs(y_c + distance * u_back)) / radius_r)
        return float(ratio)

    return float(minimize_scalar(worst, bounds=(min_gap_mm, max_gap_mm), method="bounded").x)
