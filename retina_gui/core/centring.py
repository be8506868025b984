"""Centring the screen's image on the sensor with the screen mount's lateral axes.

Section 6.2's alignment centres the facility's components by hand; with the screen's short side
filling the sensor's (section 4), the decentres and pointing errors left by mounting push the
sensor's border past the screen's edge. Here the camera measures it: a jittered dot grid
reaching the edges of the screen box the camera sees is shown and matched as the alignment's
(core.alignment.match_dots); a homography from the camera's LoSes to screen pixels, with a
cubic correction for the lenses' distortion, fitted on the matched dots carries the
sensor's border onto the screen. The border's spare to the screen's edges, `lo` on the low side
and `hi` on the high side of an axis, is balanced by moving the screen by d = (lo - hi) / 2
along it (a camera pixel that saw the screen point p sees p - d once the screen moved by d).
What is left (rotation, magnification) is the margin of hardware.coverage's centred budget.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.base import (
    CENTRING_ROLES,
    Bench,
    CameraIntrinsics,
    HardwareError,
    OperationCancelledError,
)
from hardware.coverage import sensor_grid
from retina_gui.core.alignment import alignment_dots_px, match_dots
from retina_gui.core.calibration.acquisition import show_and_grab
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.calibration.projection import ScreenCamera, camera_los
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.auto_exposure import auto_expose
from retina_gui.core.imaging.display_patterns import dots

CENTRED_MM = 0.02  # a move below this is not worth making (two screen pixels)
MAX_STEPS = 4  # measure-and-move rounds before giving up (one or two suffice)
BORDER_STEP_PX = 16  # sensor border samples
DOTS_PERCENTILE = 99.99  # the dots light about 0.1 % of the frame (as the alignment exposes)
EXPOSURE_TOLERANCE = 0.3  # of the target level: centroids need unsaturated, well-lit dots only
GRID = (15, 11)  # dot columns and rows: the distortion's cubic is fitted on ~160 dots
GRID_MARGIN = 0.03  # of the seen box: the dots reach its edges (no extrapolation to speak of)


@dataclass(frozen=True)
class Centring:
    """One measurement: the screen mount move that centres the image, and the border's spare."""

    move_mm: tuple[float, float]  # along screen_x, screen_y
    spare_mm: float  # the worst border pixel's distance inside the screen's edges (< 0: past)
    centred_spare_mm: float  # ... once the screen has moved by move_mm
    matched_dots: int

    @property
    def move_norm_mm(self) -> float:
        return float(np.hypot(*self.move_mm))

    def as_dict(self) -> dict:
        return asdict(self)


def sensor_border_px(width: int, height: int, step: int = BORDER_STEP_PX) -> NDArray[np.float64]:
    """Camera pixels along the sensor's four edges, corners included."""
    grid = sensor_grid(width, height, step)
    x, y = grid.T
    return grid[(x == 0) | (y == 0) | (x == width - 1) | (y == height - 1)]


def border_spares_px(
    border_screen_px: ArrayLike, screen_size_px: tuple[int, int]
) -> tuple[NDArray, NDArray]:
    """(lo, hi) per axis: how far inside the screen's low and high edges (pixel centres at
    integers, edges at -0.5 and size - 0.5) the border's extreme points land."""
    xy = np.asarray(border_screen_px, dtype=np.float64)
    lo = xy.min(axis=0) + 0.5
    hi = np.asarray(screen_size_px, dtype=np.float64) - 0.5 - xy.max(axis=0)
    return lo, hi


def _cubic(xy: NDArray) -> NDArray:
    x, y = xy.T
    return np.column_stack([x**i * y**j for i in range(4) for j in range(4 - i)])


def fit_los_to_screen(los: NDArray, screen_px: NDArray) -> Callable[[NDArray], NDArray[np.float64]]:
    """Camera LoSes -> screen pixels: a homography (least median of squares) plus a cubic
    fitted to what it leaves (the facility's and the camera's distortion, radial to third
    order)."""
    homography, _ = cv2.findHomography(los, screen_px, cv2.LMEDS)
    if homography is None:
        raise RetinaError("the dot grid could not be fitted; check that the dots are not aligned")

    def projective(xy: NDArray) -> NDArray:
        return cv2.perspectiveTransform(xy.reshape(-1, 1, 2), homography).reshape(-1, 2)

    correction, *_ = np.linalg.lstsq(_cubic(los), screen_px - projective(los), rcond=None)
    return lambda xy: projective(xy) + _cubic(xy) @ correction


def measure_centring(
    image: ArrayLike,
    screen_dots_px: ArrayLike,
    screen_camera: ScreenCamera,
    intrinsics: CameraIntrinsics,
    pixel_pitch_mm: float,
) -> Centring:
    """The screen move that balances the sensor border's spare, from a camera frame of
    `screen_dots_px` shown on the display."""
    shown = np.asarray(screen_dots_px, dtype=np.float64)
    spots, dot_index, spot_index = match_dots(image, screen_camera.los(shown), intrinsics)
    seen = camera_los(spots.xy_px[spot_index], intrinsics)
    to_screen = fit_los_to_screen(seen, shown[dot_index])
    border = camera_los(sensor_border_px(intrinsics.width, intrinsics.height), intrinsics)
    lo, hi = border_spares_px(to_screen(border), (screen_camera.width, screen_camera.height))
    move = (lo - hi) / 2.0
    return Centring(
        move_mm=(float(move[0] * pixel_pitch_mm), float(move[1] * pixel_pitch_mm)),
        spare_mm=float(min(lo.min(), hi.min()) * pixel_pitch_mm),
        centred_spare_mm=float(((lo + hi) / 2.0).min() * pixel_pitch_mm),
        matched_dots=len(dot_index),
    )


def centring_dots_px(bench: Bench, screen_camera: ScreenCamera) -> NDArray[np.float64]:
    """The jittered dot grid (GRID) over the screen box the design shows the camera."""
    display = bench.display
    seen = visible_region(screen_camera, bench.camera.intrinsics)
    columns, rows = GRID
    return alignment_dots_px(display.width, display.height, columns, rows, GRID_MARGIN, seen=seen)


def centre_screen(
    bench: Bench,
    screen_camera: ScreenCamera,
    tolerance_mm: float = CENTRED_MM,
    max_steps: int = MAX_STEPS,
    progress: Callable[[float, str], None] | None = None,
    cancel: threading.Event | None = None,
) -> list[Centring]:
    """Measure and move the screen mount (stages screen_x, screen_y; a manual one asks the
    operator) until the move left is within `tolerance_mm`; every measurement, the last one
    taken where the screen ends up. Both axes are checked against their soft limits before
    either moves."""
    missing = [role for role in CENTRING_ROLES if role not in bench.stages]
    if missing:
        raise RetinaError(
            f"bench '{bench.name}' has no {' and '.join(missing)} stage: add the screen mount's "
            "lateral axes ([stages.screen_x] and [stages.screen_y]) to its profile, or centre "
            "the screen by hand on the alignment's boresight offset"
        )
    display, camera = bench.display, bench.camera
    shown = centring_dots_px(bench, screen_camera)
    frame = dots(display.width, display.height, shown, bit_depth=display.bit_depth)
    before = float(camera.exposure_us)
    report = progress or (lambda _fraction, _text: None)
    measured: list[Centring] = []
    try:
        for step in range(max_steps + 1):
            if cancel is not None and cancel.is_set():
                raise OperationCancelledError("centring cancelled: the screen stays where it is")
            report(step / (max_steps + 1), f"centring: measurement {step + 1}")
            image = auto_expose(
                camera,
                percentile=DOTS_PERCENTILE,
                tolerance=EXPOSURE_TOLERANCE,
                grab=lambda: show_and_grab(bench, frame),
            ).frame
            result = measure_centring(
                image.data, shown, screen_camera, camera.intrinsics, display.pixel_pitch_mm
            )
            measured.append(result)
            if result.move_norm_mm <= tolerance_mm or step == max_steps:
                return measured
            _move_mount(bench, result.move_mm)
    finally:
        camera.set_exposure(before)
    return measured


def _move_mount(bench: Bench, move_mm: tuple[float, float]) -> None:
    stages = [bench.stages[role] for role in CENTRING_ROLES]
    targets = [stage.position_mm + delta for stage, delta in zip(stages, move_mm, strict=True)]
    for role, stage, target in zip(CENTRING_ROLES, stages, targets, strict=True):
        low, high = stage.limits_mm
        if not low <= target <= high:
            raise HardwareError(
                f"centring needs {role} at {target:+.3f} mm, outside its soft limits "
                f"[{low:g}, {high:g}] mm: the screen sits too far off the axis for its mount; "
                "re-seat the screen (or the lens carriers) closer to the rail's axis"
            )
    for stage, target in zip(stages, targets, strict=True):
        stage.move_to(target)
        stage.wait()
