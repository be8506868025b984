"""Focusing the screen stage on the camera's images (section 6.2's alignment, measured).

The alignment's focus metric is the median Gaussian-equivalent sigma of the dot grid's
unsaturated spots (core.alignment). Defocus widens the blur in proportion to the screen's
distance from best focus, so sigma^2 = sigma_0^2 + k (z - z_0)^2 is a parabola in the stage
position z: five positions over +-span give its vertex, three more around that vertex at a sixth
of the span refine it, and the stage is left at the refined vertex. The exposure is the
alignment's, set where the stage starts for the first pass and at its vertex for the second (a
pass keeps one exposure: the spots that clip drop out of the median, the faint ones' sigma reads
lower at a longer one); a position whose spots all clip is exposed again.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardware.base import Bench, OperationCancelledError
from retina_gui.core.alignment import alignment_dots_px, measure_alignment
from retina_gui.core.calibration.acquisition import show_and_grab
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.auto_exposure import auto_expose, saturation_dn
from retina_gui.core.imaging.display_patterns import dots

FOCUS_SPAN_MM = 1.5  # the first pass samples the screen stage this far either side
COARSE = np.linspace(-1.0, 1.0, 5)  # of the span
FINE = np.array([-1.0, 0.0, 1.0]) / 6.0  # of the span, around the first vertex
DOTS_PERCENTILE = 99.99  # the alignment's exposure: the dots light about 0.1 % of the frame


@dataclass(frozen=True)
class Focus:
    """Where the screen stage was left, the spot there, and every (position, sigma) measured."""

    position_mm: float
    spot_sigma_px: float
    samples: tuple[tuple[float, float], ...]


def parabola_vertex(z_mm: np.ndarray, sigma_px: np.ndarray) -> float:
    """The position of least sigma^2 by a parabola through the samples (their best sample when
    they show no minimum), kept within the sampled range."""
    z, value = np.asarray(z_mm, dtype=float), np.asarray(sigma_px, dtype=float) ** 2
    good = np.isfinite(value)
    if good.sum() < 3:
        raise RetinaError(
            "the focus metric failed at most positions (every spot saturated or none matched): "
            "check the exposure and that the camera sees the dot grid"
        )
    a, b, _ = np.polyfit(z[good], value[good], 2)
    best = float(z[good][np.argmin(value[good])])
    vertex = -b / (2.0 * a) if a > 0 else best
    return float(np.clip(vertex, z[good].min(), z[good].max()))


def focus_screen(
    bench: Bench,
    screen_camera: ScreenCamera,
    span_mm: float = FOCUS_SPAN_MM,
    progress: Callable[[float, str], None] | None = None,
    cancel: threading.Event | None = None,
) -> Focus:
    """Move the screen stage (a manual one asks the operator) to the best focus the dot grid's
    spots show; the camera's exposure is put back."""
    stage, camera, display = bench.stages["screen"], bench.camera, bench.display
    seen = visible_region(screen_camera, camera.intrinsics)
    shown = alignment_dots_px(display.width, display.height, seen=seen)
    frame = dots(display.width, display.height, shown, bit_depth=display.bit_depth)
    report = progress or (lambda _fraction, _text: None)
    start, samples = float(stage.position_mm), []

    def sigma_at(z: float) -> float:
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError("focusing cancelled: the screen stage stays where it is")
        report(len(samples) / (len(COARSE) + len(FINE) + 1), f"focus: screen at {z:.2f} mm")
        stage.move_to(z)
        stage.wait()
        sigma = measured_sigma()
        if not np.isfinite(sigma):  # sharper here than where exposed: every spot clipped
            expose()
            sigma = measured_sigma()
        samples.append((float(stage.position_mm), sigma))
        return sigma

    def measured_sigma() -> float:
        image = show_and_grab(bench, frame)
        bits = image.bit_depth
        result = measure_alignment(
            image.data, shown, screen_camera, camera.intrinsics, saturation_dn(bits)
        )
        return result.spot_sigma_px

    def expose() -> None:
        auto_expose(camera, percentile=DOTS_PERCENTILE, grab=lambda: show_and_grab(bench, frame))

    before = float(camera.exposure_us)
    try:
        expose()  # as the alignment's measurement is, where the stage starts
        coarse = start + span_mm * COARSE
        vertex = parabola_vertex(coarse, [sigma_at(z) for z in coarse])
        stage.move_to(vertex)  # exposed again near focus, where the spots are sharpest
        stage.wait()
        expose()
        fine = vertex + span_mm * FINE
        vertex = parabola_vertex(fine, [sigma_at(z) for z in fine])
        sigma = sigma_at(vertex)
    finally:
        camera.set_exposure(before)
    return Focus(float(stage.position_mm), sigma, tuple(samples))
