"""Sensor coverage: how much of the camera sensor sees the screen, and the margin a design keeps.

Paper section 4 sizes the relay so that the screen's short side exactly fills the sensor's short
side. Mounted lenses are decentred, tilted and rotated within their tolerances, which moves the
screen's image on the sensor: a facility keeps a margin, i.e. it fills the sensor with the screen's
central `h_s - 2 margin` only. The alignment centres the screen's image on the sensor with the
screen mount's lateral axes (section 6.2's manual alignment; retina_gui.core.centring), which
takes out every decentre and pointing error: the default margin ("budget") is what centring
leaves under the mounting tolerance budget (MountingTolerances), expressed in mm on the screen;
"uncentred" is the budget's worst case for a screen mount that cannot be centred. Both the twin
(hardware.sim) and the design code (retina_gui.core.design) size their magnification with
`filled_height_mm`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hardware.base import FacilityOptics, HardwareError
from hardware.sim.optics import magnification

BUDGET = "budget"  # a coverage_margin_mm naming the budget of a centred screen (the default)
UNCENTRED = "uncentred"  # ... naming the budget's worst case, the screen left uncentred


@dataclass(frozen=True)
class MountingTolerances:
    """The mounting tolerance budget: each error lies within +- its figure (lens tubes in rail
    carriers; the twin draws its hidden errors within the same figures)."""

    decentre_mm: float = 0.5  # screen, relay, collimator and camera, per axis
    tilt_deg: float = 0.5  # lens groups, screen, camera pitch, yaw and roll
    screen_rotation_deg: float = 1.0  # the screen about the rail axis
    centring_mm: float = 0.02  # what centring leaves: the screen mount's micrometer reading
    magnification_pct: float = 0.5  # the alignment's magnification tolerance


MOUNTING = MountingTolerances()


def tolerance_margin_mm(
    collimator_focal_mm: float,
    magnification: float | None,
    screen_height_mm: float,
    sensor_aspect: float,
    tolerances: MountingTolerances = MOUNTING,
    centred: bool = True,
) -> float:
    """Worst-case shift (mm on the screen) of the screen's image at a sensor corner under the
    tolerance budget, for the exact-fill `magnification` (None: collimator only, M = 1).

    Centred, the image's offset is taken out to the centring tolerance: what is left is the
    corner swung by the screen's rotation plus the camera's roll (the sensor's corner, half the
    long side, sensor_aspect times half the short side, across the screen) and the
    magnification tolerance at the short side's edge. Uncentred, paraxial sensitivities in
    screen mm: the screen's own decentre d; a relay decentre moves the
    intermediate image by d (1 - M), i.e. d |1 - M| / |M| on the screen; a collimator decentre
    tilts the LoS by d / f_c and a camera pitch by the tilt, an angle a on the sky being
    a f_c / |M| on the screen; the screen's rotation plus the camera's roll swing the sensor's
    corner (half the long side, sensor_aspect times half the short side) across the screen.
    Tilted lenses about their vertex keep their chief ray to first order and are left out. The
    exact-fill magnification bounds the margin of every overfilled one (a larger |M| shrinks
    each term).
    """
    if not (collimator_focal_mm > 0 and screen_height_mm > 0 and sensor_aspect > 0):
        raise HardwareError(
            "coverage margin: the collimator focal length, screen height and sensor aspect "
            f"must be > 0, got {collimator_focal_mm}, {screen_height_mm}, {sensor_aspect}"
        )
    t = tolerances
    rotation = math.radians(t.screen_rotation_deg + t.tilt_deg)
    corner = screen_height_mm / 2.0 * sensor_aspect * math.sin(rotation)
    if centred:
        scale = screen_height_mm / 2.0 * t.magnification_pct / 100.0
        return float(t.centring_mm + corner + scale)
    m = 1.0 if magnification is None else abs(magnification)
    relay = 0.0 if magnification is None else t.decentre_mm * abs(1.0 - magnification) / m
    pointing = math.tan(math.radians(t.tilt_deg)) * collimator_focal_mm / m
    return float(t.decentre_mm + relay + t.decentre_mm / m + pointing + corner)


def margin_mm(margin: float | str, screen_height_mm: float) -> float:
    """A margin given as mm (a number) or as a share of the screen's short side ("5%")."""
    if isinstance(margin, str):
        text = margin.strip()
        try:
            value = (
                float(text[:-1]) * screen_height_mm / 100.0 if text.endswith("%") else float(text)
            )
        except ValueError:
            value = math.nan
    else:
        value = float(margin)
    if not (math.isfinite(value) and 0 <= value < screen_height_mm / 2.0):
        raise HardwareError(
            f"coverage margin {margin!r} must be mm (or a % of the screen's short side) in "
            f"[0, {screen_height_mm / 2.0:g}) mm"
        )
    return value


def filled_height_mm(screen_height_mm: float, coverage_margin_mm: float) -> float:
    """The screen height whose image fills the sensor's short side: the margin off each edge."""
    return screen_height_mm - 2.0 * margin_mm(coverage_margin_mm, screen_height_mm)


def sensor_grid(width: int, height: int, step: int = 8) -> np.ndarray:
    """Camera pixels (x, y) sampling the whole sensor every `step` pixels, its last row and
    column included (the border decides the coverage)."""
    xs = np.unique(np.append(np.arange(0, width, step), width - 1)).astype(np.float64)
    ys = np.unique(np.append(np.arange(0, height, step), height - 1)).astype(np.float64)
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def covered_fraction(
    screen_xy_px: np.ndarray, screen_size_px: tuple[int, int], margin_px: float = 0.0
) -> float:
    """Share of sensor samples whose line of sight lands on the screen's active area (screen
    pixel coordinates, pixel centres at integers) at least `margin_px` inside its edges."""
    xy = np.asarray(screen_xy_px, dtype=np.float64)
    width, height = screen_size_px
    low, high = margin_px - 0.5, np.array([width, height]) - 0.5 - margin_px
    inside = np.all((xy >= low) & (xy <= high), axis=1) & np.all(np.isfinite(xy), axis=1)
    return float(inside.mean()) if len(xy) else 0.0


def facility_margin_mm(
    optics: FacilityOptics, sensor_aspect: float, screen_height_mm: float
) -> float:
    """The margin (mm on the screen) a bench's nominal design keeps: its profile's
    coverage_margin_mm in mm or %, "budget" (the default, omitted) for what centring leaves
    under the tolerance budget, "uncentred" for the budget's worst case (0: the paper's exact
    fill). A collimator-only facility has no relay to size: its focal length alone sets the
    field, its margin is 0."""
    margin = BUDGET if optics.coverage_margin_mm is None else optics.coverage_margin_mm
    if margin not in (BUDGET, UNCENTRED):
        return margin_mm(margin, screen_height_mm)
    if optics.relay is None:
        return 0.0
    f_c = optics.collimator.focal_mm
    exact = magnification(f_c, optics.design_fov_deg, screen_height_mm)
    budget = tolerance_margin_mm(
        f_c, exact, screen_height_mm, sensor_aspect, centred=margin == BUDGET
    )
    return margin_mm(budget, screen_height_mm)


def paraxial_coverage(
    screen_mm: tuple[float | None, float],
    sensor_mm: tuple[float | None, float],
    screen_mm_per_sensor_mm: float,
    margin: float = 0.0,
) -> float:
    """Share of the sensor whose line of sight lands on the screen at least `margin` mm inside
    its edges, in the paraxial (pinhole, centred) model: the sensor's image on the screen is a
    rectangle `screen_mm_per_sensor_mm` times the sensor's (width, height); a width None (screen
    or sensor) counts the short side only."""
    share = 1.0
    for screen, sensor in zip(screen_mm, sensor_mm, strict=True):
        if screen is None or sensor is None:
            continue
        ratio = (screen - 2.0 * margin) / (sensor * screen_mm_per_sensor_mm)
        share *= float(np.clip(ratio + 1e-12, 0.0, 1.0))  # a margin sized to fill it fills it
    return share
