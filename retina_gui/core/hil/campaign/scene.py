"""One campaign frame's scene: drawn from (seed, frame index), compensated upstream, in display DN.

Stars follow the compensation panel: a star field in the screen region the camera sees, the stars
the facility can show (visible_stars), compensated point sources or spots (star_display_image).
The Moon is ray-cast and remapped by the pixelic compensator, as in the panel.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hardware.base import RadiometricCurve
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.hil.campaign.spec import CampaignSpec
from retina_gui.core.hil.preview import STAR_MARGIN_PX
from retina_gui.core.hil.scenes import MoonScene, StarField, moon_scene, star_field
from retina_gui.core.hil.stars import StarVisibility, star_display_image, star_visibility
from retina_gui.core.imaging.radiometry import display_frame


@dataclass(frozen=True)
class CampaignScene:
    """A frame's scene (a star field or a Moon), its compensated display DN frame and truth."""

    truth: StarField | MoonScene
    display_dn: NDArray
    metadata: dict[str, Any]  # the truth, JSON-able (scene_truth)
    # stars drawn but not shown, by reason: stars_off_screen (coverage), stars_off_camera
    lost: dict[str, int] = field(default_factory=dict)


def frame_rng(spec: CampaignSpec, index: int) -> np.random.Generator:
    """The random stream of frame `index`: the same whatever the frames before it."""
    return np.random.default_rng([spec.seed, index])


def draw_moon(calibration: Calibration, spec: CampaignSpec, index: int) -> tuple[MoonScene, float]:
    """Frame `index`'s Moon and its angular radius (deg): radius, phase, Sun angle and centre
    offset drawn from the spec's ranges."""
    rng, moon, screen = frame_rng(spec, index), spec.moon, calibration.screen
    radius, phase, sun, offset = (
        rng.uniform(*bounds)
        for bounds in (
            moon.angular_radius_deg,
            moon.phase_deg,
            moon.sun_angle_deg,
            moon.centre_offset_px,
        )
    )
    direction = rng.uniform(0, 2 * np.pi)
    centre = screen.centre_px + offset * np.array([np.cos(direction), np.sin(direction)])
    return moon_scene(screen, centre, radius, phase, sun, moon.shading), float(radius)


def draw_stars(calibration: Calibration, spec: CampaignSpec, index: int) -> StarField:
    """Frame `index`'s star field, the stars the facility can show and the camera can see."""
    return frame_stars(calibration, spec, index).field


def frame_stars(calibration: Calibration, spec: CampaignSpec, index: int) -> StarVisibility:
    """Frame `index`'s stars the facility can show and the camera can see, and the count of
    those it cannot by reason."""
    stars = spec.stars
    region = visible_region(calibration.screen, calibration.camera, STAR_MARGIN_PX)
    seed = int(frame_rng(spec, index).integers(2**63))
    drawn = star_field(
        region, stars.n_stars, stars.magnitudes, stars.count_slope, stars.min_separation_px, seed
    )
    return star_visibility(calibration, drawn)


def build_scene(
    calibration: Calibration,
    spec: CampaignSpec,
    index: int,
    curve: RadiometricCurve,
    compensator: PixelicCompensator | None = None,
) -> CampaignScene:
    """Draw frame `index`, compensate it upstream and convert it to display DN through `curve`."""
    if spec.kind == "stars":
        visibility = frame_stars(calibration, spec, index)
        stars = visibility.field
        image = star_display_image(calibration, stars, spec.compensation, spec.stars.psf_sigma_px)
        lost = {
            "stars_off_screen": visibility.off_screen,
            "stars_off_camera": visibility.off_camera,
        }
        return CampaignScene(
            stars, display_frame(image, curve), star_truth(calibration, stars), lost
        )
    moon, radius_deg = draw_moon(calibration, spec, index)
    compensator = compensator or PixelicCompensator(calibration)
    image = compensator.apply(moon.image.astype(np.float32))
    return CampaignScene(
        moon, display_frame(image, curve), moon_truth(calibration, moon, radius_deg)
    )


def star_truth(calibration: Calibration, field: StarField) -> dict[str, Any]:
    """The stars' screen positions (px), intended LoS (K_s^-1) and magnitudes, JSON-able."""
    return {
        "screen_xy_px": field.xy_px.tolist(),
        "los": calibration.screen.los(field.xy_px).tolist(),
        "magnitude": field.magnitude.tolist(),
    }


def moon_truth(calibration: Calibration, moon: MoonScene, radius_deg: float) -> dict[str, Any]:
    """The Moon's limb ellipse (screen px), centre LoS, angular radius, phase and Sun angle."""
    limb = moon.limb
    return {
        "angular_radius_deg": radius_deg,
        "centre_px": limb.centre_px.tolist(),
        "centre_los": calibration.screen.los(limb.centre_px)[0].tolist(),
        "radii_px": limb.radii_px.tolist(),
        "limb_angle_deg": limb.angle_deg,
        "phase_angle_deg": moon.phase_angle_deg,
        "sun_position_angle_deg": moon.sun_position_angle_deg,
        "shading": moon.shading,
    }
