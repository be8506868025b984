"""Vignetting ray cast of paper section 4.2 with the camera distance s_cam in closed form.

The extremal rays (field +-FoV/2 through the pupil edges +-d_cam/2) are cast back from the camera
pupil, placed s_cam before the collimator, through the collimator to the relay. With t = tan(FoV/2),
h = d_cam/2, k = s_ri/f_c and D = s_ri + f_c (the collimator-to-relay gap) the ray heights are

    r_c = s t + h                      (collimator)
    r_r = k h + t |k s - D|            (relay: y_r = -k y_0 + u (D - k s) for a ray (y_0, u))

so max(r_r/R_r, r_c/R_c) is convex and piecewise linear in s: its minimum over s >= 0 is at s = 0,
where r_c/R_c meets the falling branch of r_r/R_r, or at the vertex s = D/k, whichever comes first.
A single-lens facility (collimator only) has no r_r; its optimum is the pupil at the lens (s = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.paraxial import check_fov, check_positive


@dataclass(frozen=True)
class Vignetting:
    """Extremal ray heights (mm) at both lenses for a camera pupil s_cam before the collimator.

    `relay_ray_height_mm` is None for a single-lens facility. `lens_usage_pct` is the paper's
    optical performance index L%max = 100 max(r_r/R_r, r_c/R_c); above 100 the image vignettes.
    """

    camera_distance_mm: NDArray[np.float64]
    collimator_ray_height_mm: NDArray[np.float64]
    relay_ray_height_mm: NDArray[np.float64] | None
    lens_usage_pct: NDArray[np.float64]

    @property
    def vignetted(self) -> NDArray[np.bool_]:
        """True where a ray misses a lens (r_r > R_r or r_c > R_c)."""
        return self.lens_usage_pct > 100


def collimator_ray_height_mm(
    camera_distance_mm: ArrayLike, fov_deg: ArrayLike, pupil_mm: ArrayLike
) -> NDArray[np.float64]:
    """r_c = s_cam tan(FoV/2) + d_cam/2, the highest extremal ray on the collimator."""
    t = np.tan(np.radians(check_fov(fov_deg)) / 2)
    return np.asarray(camera_distance_mm, dtype=float) * t + np.asarray(pupil_mm, dtype=float) / 2


def relay_ray_height_mm(
    camera_distance_mm: ArrayLike,
    fov_deg: ArrayLike,
    pupil_mm: ArrayLike,
    relay_to_image_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
) -> NDArray[np.float64]:
    """r_r = (s_ri/f_c) d_cam/2 + tan(FoV/2) |s_cam s_ri/f_c - (s_ri + f_c)|, on the relay."""
    t = np.tan(np.radians(check_fov(fov_deg)) / 2)
    s_ri = np.asarray(relay_to_image_mm, dtype=float)
    f_c = np.asarray(collimator_focal_mm, dtype=float)
    k = s_ri / f_c
    s = np.asarray(camera_distance_mm, dtype=float)
    return k * np.asarray(pupil_mm, dtype=float) / 2 + t * np.abs(k * s - (s_ri + f_c))


def optimal_camera_distance_mm(
    fov_deg: ArrayLike,
    pupil_mm: ArrayLike,
    relay_to_image_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    relay_radius_mm: ArrayLike,
    collimator_radius_mm: ArrayLike,
) -> NDArray[np.float64]:
    """The s_cam >= 0 that minimises max(r_r/R_r, r_c/R_c), in closed form (module docstring)."""
    t = np.tan(np.radians(check_fov(fov_deg)) / 2)
    h = np.asarray(pupil_mm, dtype=float) / 2
    f_c = np.asarray(collimator_focal_mm, dtype=float)
    s_ri = np.asarray(relay_to_image_mm, dtype=float)
    r_r = np.asarray(relay_radius_mm, dtype=float)
    r_c = np.asarray(collimator_radius_mm, dtype=float)
    k = s_ri / f_c
    gap = s_ri + f_c
    vertex = gap / k  # where the relay height is smallest
    # (s t + h) / R_c = (k h + t (D - k s)) / R_r, solved for s
    crossing = (r_c * (k * h + t * gap) - r_r * h) / (t * (r_r + k * r_c))
    return np.maximum(np.minimum(crossing, vertex), 0.0)


def cast_extremal_rays(
    fov_deg: ArrayLike,
    pupil_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    collimator_radius_mm: ArrayLike,
    relay_to_image_mm: ArrayLike | None = None,
    relay_radius_mm: ArrayLike | None = None,
    camera_distance_mm: ArrayLike | None = None,
) -> Vignetting:
    """Ray heights and L%max; s_cam defaults to its optimum (the paper's look-up table).

    Leave `relay_to_image_mm` and `relay_radius_mm` out for a single-lens facility.
    """
    check_positive("camera pupil diameter", pupil_mm)
    f_c = check_positive("collimator focal length", collimator_focal_mm)
    big_r_c = check_positive("collimator radius", collimator_radius_mm)
    single_lens = relay_to_image_mm is None
    if single_lens != (relay_radius_mm is None):
        raise RetinaError(
            "give both the relay-to-image distance and the relay radius (two-lens facility) "
            "or neither (single-lens facility)"
        )
    if not single_lens:
        s_ri = check_positive("relay-to-image distance", relay_to_image_mm)
        big_r_r = check_positive("relay radius", relay_radius_mm)
    if camera_distance_mm is None:
        if single_lens:
            camera_distance_mm = np.zeros(np.broadcast_shapes(np.shape(fov_deg), np.shape(f_c)))
        else:
            camera_distance_mm = optimal_camera_distance_mm(
                fov_deg, pupil_mm, s_ri, f_c, big_r_r, big_r_c
            )
    s_cam = np.asarray(camera_distance_mm, dtype=float)
    if not np.all(s_cam >= 0):
        raise RetinaError(
            f"camera distance to the collimator must be >= 0 mm, got {camera_distance_mm!r}"
        )
    r_c = collimator_ray_height_mm(s_cam, fov_deg, pupil_mm)
    usage = r_c / big_r_c
    r_r = None
    if not single_lens:
        r_r = relay_ray_height_mm(s_cam, fov_deg, pupil_mm, s_ri, f_c)
        usage = np.maximum(usage, r_r / big_r_r)
    return Vignetting(
        camera_distance_mm=np.broadcast_to(s_cam, usage.shape),
        collimator_ray_height_mm=r_c,
        relay_ray_height_mm=r_r,
        lens_usage_pct=100 * usage,
    )
