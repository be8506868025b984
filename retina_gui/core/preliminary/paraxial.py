"""The two-lens paraxial model of the facility (paper section 4.1, slips fixed per ARCHITECTURE.md).

Thin lenses, distances between principal planes, the relayed image real and inverted (M < 0).
Every function broadcasts over numpy arrays of any shape; scalars in give numpy scalars out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retina_gui.core.errors import RetinaError

SCREEN_HEIGHT_MM = 11.75  # short side of the OLED microdisplay (paper section 3)


def _offending(array: NDArray, ok: NDArray[np.bool_]) -> str:
    """The first bad value of an array (and how many there are), for error messages."""
    bad = array[~ok] if array.ndim else array.reshape(1)
    return f"{bad[0]:g}" if bad.size == 1 else f"{bad[0]:g} ({bad.size} bad values)"


def check_positive(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return `value` as a float array, or raise RetinaError if any entry is not finite and > 0."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise RetinaError(f"{name} must be a number, got {value!r}") from error
    ok = np.isfinite(array) & (array > 0)
    if not np.all(ok):
        raise RetinaError(f"{name} must be a finite positive number, got {_offending(array, ok)}")
    return array


def check_fov(fov_deg: ArrayLike) -> NDArray[np.float64]:
    """Return the full-cone FoV as a float array, or raise RetinaError outside (0, 180) degrees."""
    try:
        array = np.asarray(fov_deg, dtype=float)
    except (TypeError, ValueError) as error:
        raise RetinaError(f"field of view must be a number of degrees, got {fov_deg!r}") from error
    ok = np.isfinite(array) & (array > 0) & (array < 180)
    if not np.all(ok):
        raise RetinaError(
            "field of view must lie strictly between 0 and 180 degrees, "
            f"got {_offending(array, ok)}"
        )
    return array


def magnification(
    collimator_focal_mm: ArrayLike,
    fov_deg: ArrayLike,
    screen_height_mm: ArrayLike = SCREEN_HEIGHT_MM,
) -> NDArray[np.float64]:
    """Relay magnification that fits the screen to the camera FoV: M = -2 (f_c/h_s) tan(FoV/2)."""
    f_c = check_positive("collimator focal length", collimator_focal_mm)
    h_s = check_positive("screen height", screen_height_mm)
    half_fov = np.radians(check_fov(fov_deg)) / 2
    return -2 * (f_c / h_s) * np.tan(half_fov)  # eq. (facilityEquation)


def fov_served_deg(
    collimator_focal_mm: ArrayLike,
    magnification: ArrayLike,
    screen_height_mm: ArrayLike = SCREEN_HEIGHT_MM,
) -> NDArray[np.float64]:
    """Camera full-cone FoV that a relayed image of magnification M fills: the inverse of M(FoV)."""
    f_c = check_positive("collimator focal length", collimator_focal_mm)
    h_s = check_positive("screen height", screen_height_mm)
    image_height = -np.asarray(magnification, dtype=float) * h_s  # eq. (magnificationheight)
    return np.degrees(2 * np.arctan(image_height / (2 * f_c)))


def single_lens_fov_deg(
    collimator_focal_mm: ArrayLike, screen_height_mm: ArrayLike = SCREEN_HEIGHT_MM
) -> NDArray[np.float64]:
    """FoV of a single-lens facility (screen in the collimator focal plane, no relay: M = -1)."""
    return fov_served_deg(collimator_focal_mm, -1.0, screen_height_mm)


def screen_to_relay_mm(relay_focal_mm: ArrayLike, magnification: ArrayLike) -> NDArray[np.float64]:
    """Screen to relay distance s_sr = f_r (1 - 1/M) (eq. distscreen2relay)."""
    return np.asarray(relay_focal_mm, dtype=float) * (
        1 - 1 / np.asarray(magnification, dtype=float)
    )


def relay_to_image_mm(relay_focal_mm: ArrayLike, magnification: ArrayLike) -> NDArray[np.float64]:
    """Relay to relayed-image distance s_ri = f_r (1 - M) (eq. distrelay2image)."""
    return np.asarray(relay_focal_mm, dtype=float) * (1 - np.asarray(magnification, dtype=float))


@dataclass(frozen=True)
class ParaxialLayout:
    """Distances (mm, between principal planes) that set a camera FoV on the two-lens facility."""

    relay_focal_mm: NDArray[np.float64]
    collimator_focal_mm: NDArray[np.float64]
    fov_deg: NDArray[np.float64]
    screen_height_mm: float
    magnification: NDArray[np.float64]
    screen_to_relay_mm: NDArray[np.float64]
    relay_to_image_mm: NDArray[np.float64]
    image_to_collimator_mm: NDArray[np.float64]

    @property
    def relay_to_collimator_mm(self) -> NDArray[np.float64]:
        """s_rc = s_ri + f_c, the gap between the relay and the collimator."""
        return self.relay_to_image_mm + self.image_to_collimator_mm

    @property
    def screen_to_collimator_mm(self) -> NDArray[np.float64]:
        """Total length s_sc = s_sr + s_ri + f_c (the paper's printed formula drops 2 f_r)."""
        return self.screen_to_relay_mm + self.relay_to_collimator_mm


def paraxial_layout(
    relay_focal_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    fov_deg: ArrayLike,
    screen_height_mm: float = SCREEN_HEIGHT_MM,
) -> ParaxialLayout:
    """The facility layout for focal lengths f_r, f_c and a camera FoV (arrays broadcast)."""
    f_r = check_positive("relay focal length", relay_focal_mm)
    f_c = check_positive("collimator focal length", collimator_focal_mm)
    m = magnification(f_c, fov_deg, screen_height_mm)
    f_r, f_c, m = np.broadcast_arrays(f_r, f_c, m)
    return ParaxialLayout(
        relay_focal_mm=f_r,
        collimator_focal_mm=f_c,
        fov_deg=np.broadcast_to(np.asarray(fov_deg, dtype=float), m.shape),
        screen_height_mm=float(screen_height_mm),
        magnification=m,
        screen_to_relay_mm=screen_to_relay_mm(f_r, m),
        relay_to_image_mm=relay_to_image_mm(f_r, m),
        image_to_collimator_mm=f_c,  # s_ic = f_c: the image sits in the collimator focal plane
    )


@dataclass(frozen=True)
class StageImaging:
    """What a thin-lens facility does with the stages where they are (positions along the rail)."""

    magnification: NDArray[np.float64]
    screen_to_relay_mm: NDArray[np.float64]
    relay_to_image_mm: NDArray[np.float64]
    image_position_mm: NDArray[np.float64]
    focal_plane_position_mm: NDArray[np.float64]
    defocus_mm: NDArray[np.float64]
    fov_served_deg: NDArray[np.float64]


def imaging_from_positions(
    relay_focal_mm: ArrayLike,
    collimator_focal_mm: ArrayLike,
    screen_position_mm: ArrayLike,
    relay_position_mm: ArrayLike,
    collimator_position_mm: ArrayLike,
    screen_height_mm: float = SCREEN_HEIGHT_MM,
) -> StageImaging:
    """Actual magnification, relayed-image position, defocus and served FoV for measured stages.

    Positions are of the principal planes along the rail, increasing from screen to camera. The
    defocus is the relayed image position minus the collimator's front focal plane position
    (positive: the image lies past the focal plane, towards the collimator).
    """
    f_r = check_positive("relay focal length", relay_focal_mm)
    f_c = check_positive("collimator focal length", collimator_focal_mm)
    z_s, z_r, z_c = (
        np.asarray(z, dtype=float)
        for z in (screen_position_mm, relay_position_mm, collimator_position_mm)
    )
    s_sr = z_r - z_s
    real = s_sr > f_r
    if not np.all(real):
        raise RetinaError(
            "the relay must sit farther than its focal length from the screen to form a real "
            f"image, but the screen-to-relay distance is {_offending(s_sr, real)} mm for a relay "
            f"focal length of {np.max(f_r):g} mm; move the relay away from the screen"
        )
    if not np.all(z_c > z_r):
        raise RetinaError(
            "the collimator must sit after the relay on the rail; check the positions"
        )
    s_ri = 1 / (1 / f_r - 1 / s_sr)  # thin-lens equation (eq. basiclengthequation)
    m = -s_ri / s_sr  # eq. (magnificationdistance)
    image = z_r + s_ri
    focal_plane = z_c - f_c
    return StageImaging(
        magnification=m,
        screen_to_relay_mm=s_sr,
        relay_to_image_mm=s_ri,
        image_position_mm=image,
        focal_plane_position_mm=focal_plane,
        defocus_mm=image - focal_plane,
        fov_served_deg=fov_served_deg(f_c, m, screen_height_mm),
    )
