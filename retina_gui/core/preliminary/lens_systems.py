"""Ray-transfer (ABCD) matrices, equivalent thick lenses and real stage positions (section 4.3).

Rays are column vectors (y, n u): height in mm and reduced slope (slope times refractive index),
so every matrix has determinant 1 and systems in air read as in the textbooks. Matrices have shape
(..., 2, 2) and broadcast, so a whole catalogue of lens pairs composes in one call. Axial positions
are signed, increasing along the light (screen towards camera).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import DEFAULT_LIMITS
from retina_gui.core.preliminary.paraxial import SCREEN_HEIGHT_MM, check_positive, paraxial_layout
from retina_gui.core.preliminary.vignetting import optimal_camera_distance_mm


def _matrix(a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
    a, b, c, d = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, b, c, d)))
    return np.stack([np.stack([a, b], axis=-1), np.stack([c, d], axis=-1)], axis=-2)


def free_space(distance_mm: ArrayLike, index: ArrayLike = 1.0) -> NDArray[np.float64]:
    """Propagation over `distance_mm` in a medium of refractive index `index`."""
    return _matrix(1.0, np.asarray(distance_mm, dtype=float) / np.asarray(index, dtype=float), 0, 1)


def thin_lens(focal_mm: ArrayLike) -> NDArray[np.float64]:
    """A thin lens of focal length `focal_mm` (negative for a diverging lens)."""
    focal = np.asarray(focal_mm, dtype=float)
    if np.any(focal == 0) or not np.all(np.isfinite(focal)):
        raise RetinaError(f"a thin lens needs a finite non-zero focal length, got {focal_mm!r}")
    return _matrix(1.0, 0.0, -1 / focal, 1.0)


def refraction(radius_mm: ArrayLike, index_before: ArrayLike, index_after: ArrayLike) -> NDArray:
    """A spherical interface of radius `radius_mm` (> 0: centre after the vertex; inf: flat)."""
    power = (np.asarray(index_after, dtype=float) - np.asarray(index_before, dtype=float)) / (
        np.asarray(radius_mm, dtype=float)
    )
    return _matrix(1.0, 0.0, -power, 1.0)


def compose(*elements: ArrayLike) -> NDArray[np.float64]:
    """System matrix of elements listed in the order the light meets them."""
    if not elements:
        raise RetinaError("compose needs at least one element matrix")
    system = np.asarray(elements[0], dtype=float)
    for element in elements[1:]:
        system = np.asarray(element, dtype=float) @ system
    return system


def thick_lens(
    radius_front_mm: ArrayLike, radius_back_mm: ArrayLike, thickness_mm: ArrayLike, index: ArrayLike
) -> NDArray[np.float64]:
    """A singlet in air: front surface, glass of `thickness_mm`, back surface."""
    return compose(
        refraction(radius_front_mm, 1.0, index),
        free_space(thickness_mm, index),
        refraction(radius_back_mm, index, 1.0),
    )


def thin_lens_system(
    focal_lengths_mm: Sequence[ArrayLike], gaps_mm: Sequence[ArrayLike]
) -> NDArray:
    """System matrix of thin lenses separated by `gaps_mm` (one gap fewer than lenses)."""
    if len(focal_lengths_mm) == 0 or len(gaps_mm) != len(focal_lengths_mm) - 1:
        raise RetinaError(
            f"a thin-lens system needs n >= 1 focal lengths and n - 1 gaps, got "
            f"{len(focal_lengths_mm)} focal lengths and {len(gaps_mm)} gaps"
        )
    elements = [thin_lens(focal_lengths_mm[0])]
    for gap, focal in zip(gaps_mm, focal_lengths_mm[1:], strict=True):
        elements += [free_space(gap), thin_lens(focal)]
    return compose(*elements)


@dataclass(frozen=True)
class EquivalentLens:
    """The thick lens equivalent to a system (mm). Principal planes are signed from the vertices:
    `front_principal_mm` from the first vertex, `back_principal_mm` from the last, + along light.
    """

    focal_mm: NDArray[np.float64]
    front_principal_mm: NDArray[np.float64]
    back_principal_mm: NDArray[np.float64]
    front_focal_mm: NDArray[np.float64]
    back_focal_mm: NDArray[np.float64]
    length_mm: NDArray[np.float64]


def equivalent_lens(system: ArrayLike, length_mm: ArrayLike = 0.0) -> EquivalentLens:
    """Equivalent focal length, principal planes and focal distances of a system matrix in air.

    `length_mm` is the first-to-last vertex distance the matrix spans. Front/back focal distances
    are measured from the first/last vertex, positive outside the system (before/after it).
    """
    m = np.asarray(system, dtype=float)
    a, c, d = m[..., 0, 0], m[..., 1, 0], m[..., 1, 1]
    if np.any(np.abs(c) < 1e-15):
        raise RetinaError(
            "the system is afocal (C = 0): it has no focal length or principal planes"
        )
    return EquivalentLens(
        focal_mm=-1 / c,
        front_principal_mm=(d - 1) / c,
        back_principal_mm=(1 - a) / c,
        front_focal_mm=d / c,
        back_focal_mm=-a / c,
        length_mm=np.broadcast_to(np.asarray(length_mm, dtype=float), c.shape),
    )


def thin_lens_equivalent(
    focal_lengths_mm: Sequence[ArrayLike], gaps_mm: Sequence[ArrayLike] = ()
) -> EquivalentLens:
    """Equivalent thick lens of thin lenses with gaps (the relay and collimator systems)."""
    length = np.sum(np.broadcast_arrays(0.0, *gaps_mm), axis=0) if gaps_mm else 0.0
    return equivalent_lens(thin_lens_system(focal_lengths_mm, gaps_mm), length)


def two_lens_focal_mm(focal_1_mm: ArrayLike, focal_2_mm: ArrayLike, gap_mm: ArrayLike) -> NDArray:
    """1/f = 1/f_1 + 1/f_2 - d/(f_1 f_2), the paper's eq. (eqFocalLength)."""
    f_1 = np.asarray(focal_1_mm, dtype=float)
    f_2 = np.asarray(focal_2_mm, dtype=float)
    return 1 / (1 / f_1 + 1 / f_2 - np.asarray(gap_mm, dtype=float) / (f_1 * f_2))


def iterated_focal_mm(
    focal_lengths_mm: Sequence[ArrayLike], gaps_mm: Sequence[ArrayLike]
) -> NDArray:
    """The two-lens formula applied lens after lens, as the paper suggests for longer systems.

    Each step replaces the lenses so far by their equivalent, so the next gap is measured from its
    back principal plane (at -f d/f_1 from the newest lens), not from the last vertex. It fails
    where a leading group is afocal; the ABCD route (`thin_lens_equivalent`) has no such gap.
    """
    thin_lens_system(focal_lengths_mm, gaps_mm)  # validates the counts
    focal = np.asarray(focal_lengths_mm[0], dtype=float)
    back_principal = np.zeros_like(focal)  # from the newest lens, + along light
    for count, (gap, next_focal) in enumerate(
        zip(gaps_mm, focal_lengths_mm[1:], strict=True), start=2
    ):
        separation = np.asarray(gap, dtype=float) - back_principal
        power = 1 / focal + 1 / np.asarray(next_focal) - separation / (focal * next_focal)
        if np.any(np.abs(power * np.minimum(np.abs(focal), np.abs(next_focal))) < 1e-12):
            raise RetinaError(
                f"the first {count} lenses form an afocal group, where the iterated two-lens "
                "formula breaks down; use thin_lens_equivalent (ABCD matrices) instead"
            )
        combined = 1 / power
        back_principal = -combined * separation / focal
        focal = combined
    return focal


@dataclass(frozen=True)
class StagePositions:
    """Where the facility's elements go along the rail (mm, screen towards camera)."""

    screen_mm: NDArray[np.float64]
    relay_first_vertex_mm: NDArray[np.float64]
    relay_mount_mm: NDArray[np.float64]
    relayed_image_mm: NDArray[np.float64]
    collimator_first_vertex_mm: NDArray[np.float64]
    collimator_mount_mm: NDArray[np.float64]
    collimator_last_vertex_mm: NDArray[np.float64]
    camera_pupil_mm: NDArray[np.float64]  # s_cam after the collimator's back principal plane
    camera_distance_mm: NDArray[np.float64]  # s_cam
    magnification: NDArray[np.float64]


def stage_positions(
    relay: EquivalentLens,
    collimator: EquivalentLens,
    fov_deg: ArrayLike,
    screen_height_mm: float = SCREEN_HEIGHT_MM,
    screen_position_mm: ArrayLike = 0.0,
    relay_mount_offset_mm: ArrayLike = 0.0,
    collimator_mount_offset_mm: ArrayLike = 0.0,
    camera_distance_mm: ArrayLike | None = None,
    pupil_mm: ArrayLike = DEFAULT_LIMITS.pupil_mm,
    relay_radius_mm: ArrayLike = DEFAULT_LIMITS.relay_radius_mm,
    collimator_radius_mm: ArrayLike = DEFAULT_LIMITS.collimator_radius_mm,
) -> StagePositions:
    """Screen, relay, collimator and camera positions that serve `fov_deg` with real lens systems.

    The paraxial distances hold between principal planes; each mount offset is the position of the
    mount's reference point relative to its system's first vertex. The camera pupil goes s_cam
    after the collimator's back principal plane: `camera_distance_mm`, or by default the s_cam
    that least vignettes a pupil of `pupil_mm` through lenses of the given clear radii (4.2).
    """
    check_positive("relay equivalent focal length", relay.focal_mm)
    check_positive("collimator equivalent focal length", collimator.focal_mm)
    layout = paraxial_layout(relay.focal_mm, collimator.focal_mm, fov_deg, screen_height_mm)
    screen = np.asarray(screen_position_mm, dtype=float)
    relay_front = screen + layout.screen_to_relay_mm
    relay_vertex = relay_front - relay.front_principal_mm
    image = relay_vertex + relay.length_mm + relay.back_principal_mm + layout.relay_to_image_mm
    collimator_vertex = image + layout.image_to_collimator_mm - collimator.front_principal_mm
    if camera_distance_mm is None:
        camera_distance_mm = optimal_camera_distance_mm(
            fov_deg,
            pupil_mm,
            layout.relay_to_image_mm,
            collimator.focal_mm,
            relay_radius_mm,
            collimator_radius_mm,
        )
    s_cam = np.broadcast_to(np.asarray(camera_distance_mm, dtype=float), image.shape)
    if not np.all(s_cam >= 0):
        raise RetinaError(
            f"the camera pupil must be >= 0 mm after the collimator, got {camera_distance_mm!r}"
        )
    collimator_back_plane = collimator_vertex + collimator.length_mm + collimator.back_principal_mm
    return StagePositions(
        screen_mm=np.broadcast_to(screen, image.shape),
        relay_first_vertex_mm=relay_vertex,
        relay_mount_mm=relay_vertex + relay_mount_offset_mm,
        relayed_image_mm=image,
        collimator_first_vertex_mm=collimator_vertex,
        collimator_mount_mm=collimator_vertex + collimator_mount_offset_mm,
        collimator_last_vertex_mm=collimator_vertex + collimator.length_mm,
        camera_pupil_mm=collimator_back_plane + s_cam,
        camera_distance_mm=s_cam,
        magnification=layout.magnification,
    )
