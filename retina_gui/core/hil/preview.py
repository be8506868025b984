"""One scene on the bench, measured (ARCHITECTURE "data flow of a HIL run"): the compensation
preview's work, headless.

A star field (point sources drawn pixelic or with the sub-pixel split), a Moon disc or an image
file (the pixelic remap) is rendered on the screen, compensated with the calibration, shown and
grabbed at a fitting exposure, and measured on the acquired frame: each star's centroid error, or
the lit limb against its truth ellipse. Images carry no truth and are only shown.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench
from retina_gui.core.calibration.acquisition import auto_expose, show_and_grab
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.limb import LimbErrors, limb_errors
from retina_gui.core.hil.scenes import moon_scene, render_star_field, star_field
from retina_gui.core.hil.stars import (
    STAR_SATURATED_SHARE,
    PointMode,
    StarErrors,
    star_display_image,
    star_errors,
    visible_stars,
)
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.radiometry import display_frame

Scene = Literal["star field", "Moon", "image file"]
SCENES: tuple[Scene, ...] = ("star field", "Moon", "image file")
STAR_MARGIN_PX = 20.0  # stars stay this far inside the screen region the camera sees
EXTENDED_TARGET_LEVEL = 0.6  # exposure of extended scenes: the 99.9th percentile at 60 %


@dataclass(frozen=True)
class StarSettings:
    """A seeded star field: how many stars, their magnitudes, spacing and (defocus) PSF."""

    n_stars: int = 300
    magnitude_range: tuple[float, float] = (2.0, 6.0)
    min_separation_px: float = 20.0
    seed: int = 0
    psf_sigma_px: float = 0.0  # 0: point sources; > 0: Gaussian spots (screen px)


@dataclass(frozen=True)
class MoonSettings:
    """A Moon disc: apparent radius, phase, Sun direction in the image and reflectance law."""

    angular_radius_deg: float = 0.8
    phase_angle_deg: float = 30.0
    sun_position_angle_deg: float = 0.0
    shading: str = "lommel-seeliger"


@dataclass(frozen=True)
class ScenePreview:
    """The intended scene, the compensated display frame, the camera frame and the errors."""

    scene: Scene
    mode: PointMode
    intended: NDArray
    display: NDArray
    camera: NDArray
    exposure_us: float
    errors: StarErrors | LimbErrors | None  # None for an image file: no truth to measure


@dataclass
class PreviewRequest:
    """What to show: the scene kind and its settings (the star mode for point sources)."""

    scene: Scene
    mode: PointMode = "subpixel"
    stars: StarSettings = field(default_factory=StarSettings)
    moon: MoonSettings = field(default_factory=MoonSettings)
    image_path: Path | None = None


def read_scene_image(path: Path, width: int, height: int) -> NDArray[np.float64]:
    """A grey image file as relative intensity in [0, 1]; it must have the display's size."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RetinaError(f"{path} is not a readable image (PNG, TIFF, JPEG)")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.shape != (height, width):
        raise RetinaError(
            f"{path} is {image.shape[1]}x{image.shape[0]} px but the display is "
            f"{width}x{height}: render the scene at the display's resolution"
        )
    full_scale = float(np.iinfo(image.dtype).max) if image.dtype.kind in "ui" else 1.0
    return image.astype(np.float64) / full_scale


def preview_scene(
    bench: Bench,
    calibration: Calibration,
    request: PreviewRequest,
    progress: Callable[[float, str], None] | None = None,
    lock: threading.RLock | None = None,
    compensator: PixelicCompensator | None = None,
) -> ScenePreview:
    """Render, compensate, show, grab and measure one scene; `lock` is held while the devices
    are used, `compensator` reuses the remap of this calibration (built when not given)."""
    report = progress or (lambda _fraction, _message: None)
    device_lock: AbstractContextManager = lock if lock is not None else nullcontext()
    screen, curve = calibration.screen, bench.display.radiometry
    report(0.05, "rendering the scene")
    field_, moon = None, None
    mode = request.mode
    if request.scene == "star field":
        settings = request.stars
        region = visible_region(screen, calibration.camera, STAR_MARGIN_PX)
        stars = star_field(
            region,
            n_stars=settings.n_stars,
            magnitude_range=settings.magnitude_range,
            min_separation_px=settings.min_separation_px,
            seed=settings.seed,
        )
        field_ = visible_stars(calibration, stars)
        psf = settings.psf_sigma_px
        intended = render_star_field(field_, screen.width, screen.height, psf)
        display = star_display_image(calibration, field_, mode, psf)
    else:
        if request.scene == "Moon":
            m = request.moon
            moon = moon_scene(
                screen,
                screen.centre_px,
                angular_radius_deg=m.angular_radius_deg,
                phase_angle_deg=m.phase_angle_deg,
                sun_position_angle_deg=m.sun_position_angle_deg,
                shading=m.shading,
            )
            intended = moon.image
        elif request.image_path is not None:
            intended = read_scene_image(request.image_path, screen.width, screen.height)
        else:
            raise RetinaError("an image-file scene needs an image: choose one")
        report(0.2, "compensating (pixelic remap)")
        remap = compensator or PixelicCompensator(calibration)
        display = remap.apply(intended.astype(np.float32))
        mode = "pixelic"
    frame_dn = display_frame(display, curve)
    report(0.4, "showing and grabbing")
    with device_lock:
        if field_ is not None:
            exposure = auto_expose(bench, frame_dn, saturated_share=STAR_SATURATED_SHARE)
            frame = show_and_grab(bench, frame_dn)
        else:
            bench.show(frame_dn)
            exposed = auto_exposure.auto_expose(bench.camera, EXTENDED_TARGET_LEVEL)
            exposure, frame = exposed.exposure_us, exposed.frame
    report(0.8, "measuring")
    errors: StarErrors | LimbErrors | None = None
    if field_ is not None:
        errors = star_errors(calibration, field_, frame.data, frame.bit_depth)
    elif moon is not None:
        errors = limb_errors(calibration, moon, frame.data)
    return ScenePreview(request.scene, mode, intended, display, frame.data, exposure, errors)
