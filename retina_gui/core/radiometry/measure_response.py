"""The display's DN -> radiance curve measured through the camera, and the camera's black level
and linearity on the way (issue 15, item 1).

Dark frames first, then a flat patch at DN max whose exposure is auto-set (the reference), an
exposure sweep of it (the camera's linearity), then the patch at each DN of a ramp dense at low
DN. Exposures come from a ladder of powers of two of the reference, each DN exposed at the
longest rung that keeps its image in the linear range, so dark frames are shared and every DN
is measured with good signal. The patch's image (through the calibration's D) minus its margin
is averaged; the ratio of a DN's black-subtracted rate (DN/us) to DN max's is its relative
radiance, vignetting and emission cancelling pixel by pixel. Repeated grabs give the uncertainty.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench, OperationCancelledError
from retina_gui.core.calibration.acquisition import Progress, show_and_grab
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import ScreenRegion
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.auto_exposure import saturation_dn
from retina_gui.core.imaging.radiometry import nominal_curve
from retina_gui.core.radiometry.photometry import patch_mask, seen_region
from retina_gui.core.radiometry.radiometric_file import CameraLinearity
from retina_gui.core.radiometry.response import DisplayResponse

LINEAR_TOLERANCE = 0.01  # a signal within 1 % of the line through zero counts as linear
LINEARITY_RUNGS = (-4, -3, -2, -1, 0, 1)  # the sweep: reference exposure x 2^rung
MIN_SIGMAS = 3.0  # a knot fainter than this many of its uncertainties is left out


@dataclass(frozen=True)
class ResponseSettings:
    """How the response is measured: the DN ramp (None: dense at low DN), grabs per DN, dark
    frames per exposure, the reference level (of full scale, at the patch's 99.9th percentile),
    and the patch (the central `patch_fraction` of the screen region seen, less `margin_px`
    screen px at its edges where the blur reaches in)."""

    knots_dn: tuple[int, ...] | None = None
    repeats: int = 2
    dark_frames: int = 2
    reference_level: float = 0.5
    patch_fraction: float = 0.5
    margin_px: float = 12.0

    def ramp(self, dn_max: int) -> NDArray[np.int64]:
        if self.knots_dn is not None:
            knots = np.unique(np.asarray(self.knots_dn, dtype=np.int64))
            if knots.size < 2 or knots[0] < 1 or knots[-1] > dn_max:
                raise RetinaError(f"response knots must be >= 2 DN levels in 1..{dn_max}")
            return np.union1d(knots, [dn_max])
        dense = np.arange(1, min(9, dn_max + 1))
        return np.union1d(dense, np.rint(np.geomspace(8, dn_max, 24)).astype(np.int64))


@dataclass(frozen=True)
class ResponseMeasurement:
    """The measured curve and camera figures, with what it took."""

    response: DisplayResponse
    camera: CameraLinearity
    reference_exposure_us: float
    exposures_us: dict[int, float]  # DN -> the exposure it was measured at
    statistics: dict = field(default_factory=dict)


class _Patch:
    """The flat patch: its display frames, the camera pixels averaged, cached dark levels."""

    def __init__(self, bench: Bench, calibration: Calibration, settings: ResponseSettings):
        seen = seen_region(calibration)
        cx, cy = (seen.x0 + seen.x1) / 2, (seen.y0 + seen.y1) / 2
        hw = (seen.x1 - seen.x0) * settings.patch_fraction / 2
        hh = (seen.y1 - seen.y0) * settings.patch_fraction / 2
        self.box = ScreenRegion(*np.rint([cx - hw, cy - hh, cx + hw, cy + hh]).astype(float))
        m = settings.margin_px
        inner = ScreenRegion(self.box.x0 + m, self.box.y0 + m, self.box.x1 - m, self.box.y1 - m)
        self.mask = patch_mask(calibration, inner)
        if self.mask.sum() < 100:
            raise RetinaError("the response patch covers under 100 camera pixels; recalibrate")
        self.bench, self.settings = bench, settings
        display = bench.display
        self.black = np.zeros((display.height, display.width), display.current_frame().dtype)
        self.darks: dict[float, tuple[float, float]] = {}  # exposure -> (mean, noise) DN
        self.grabs = 0

    def frame(self, dn: int) -> NDArray:
        frame = self.black.copy()
        box = self.box
        frame[int(box.y0) : int(box.y1) + 1, int(box.x0) : int(box.x1) + 1] = dn
        return frame

    def grab(self, image: NDArray, exposure_us: float) -> NDArray:
        self.bench.camera.set_exposure(exposure_us)
        self.grabs += 1
        return show_and_grab(self.bench, image).data[self.mask].astype(np.float64)

    def dark(self, exposure_us: float) -> tuple[float, float]:
        """Mean and temporal noise (DN) of the dark patch pixels at this exposure."""
        if exposure_us not in self.darks:
            frames = [self.grab(self.black, exposure_us) for _ in range(self.settings.dark_frames)]
            mean = float(np.mean(frames))
            noise = (
                float(np.std(frames[1] - frames[0]) / np.sqrt(2))
                if len(frames) > 1
                else float(np.std(frames[0]))
            )
            self.darks[exposure_us] = (mean, noise)
        return self.darks[exposure_us]

    def signal(self, dn: int, exposure_us: float, repeats: int) -> tuple[NDArray, float]:
        """Black-subtracted patch means (DN) of `repeats` grabs, and the brightest pixel's
        level (the 99.9th percentile, DN above black) of the first."""
        frame, black = self.frame(dn), self.dark(exposure_us)[0]
        pixels = [self.grab(frame, exposure_us) for _ in range(repeats)]
        means = np.array([p.mean() for p in pixels]) - black
        return means, float(np.percentile(pixels[0], 99.9)) - black


def _check_settings(settings: ResponseSettings) -> None:
    if settings.repeats < 1 or settings.dark_frames < 1:
        raise RetinaError("the response needs repeats >= 1 and dark_frames >= 1")
    if not 0 < settings.reference_level < 0.9:
        raise RetinaError("the response's reference_level must be in (0, 0.9) of full scale")
    if not 0 < settings.patch_fraction <= 1:
        raise RetinaError("the response's patch_fraction must be in (0, 1]")


def _linearity(
    patch: _Patch, reference_us: float, dn_max: int, step: Callable[[str], None]
) -> tuple[float, CameraLinearity, dict]:
    """The sweep at DN max: (rate DN/us at the reference, CameraLinearity, sweep points)."""
    low, high = patch.bench.camera.exposure_range_us
    exposures, signals = [], []
    for exposure in (reference_us * 2.0**r for r in LINEARITY_RUNGS):
        if not low <= exposure <= high:
            step(f"linearity {exposure:.0f} us: beyond the camera's exposures")
            continue
        step(f"linearity {exposure:.0f} us")
        exposures.append(exposure)
        signals.append(patch.signal(dn_max, exposure, 1)[0][0])
    t, s = np.array(exposures), np.array(signals)
    below = t <= reference_us  # the line is fitted where the sweep is surely linear
    slope = float(np.sum(s[below] * t[below]) / np.sum(t[below] ** 2))
    deviation = s / (slope * t) - 1.0
    linear = np.cumprod(np.abs(deviation) <= LINEAR_TOLERANCE).astype(bool)  # from the bottom
    black, noise = patch.dark(reference_us)
    camera = CameraLinearity(
        black_level_dn=black,
        noise_dn=noise,
        max_deviation=float(np.max(np.abs(deviation[linear]), initial=0.0)),
        linear_limit_dn=float(np.max(s[linear], initial=0.0)),
    )
    if camera.linear_limit_dn <= 0:
        raise RetinaError(
            "the camera's signal is not proportional to its exposure even at the shortest "
            "ones; check the camera (gain, dark level) and that the display is steady"
        )
    return slope, camera, {"exposures_us": exposures, "signal_dn": signals}


def measure_response(
    bench: Bench,
    calibration: Calibration,
    settings: ResponseSettings | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> ResponseMeasurement:
    """Measure the display's DN -> relative radiance curve and the camera's linearity.

    The camera's exposure and the display are put back as they were; OperationCancelledError
    when `cancel` is set between grabs."""
    settings = settings or ResponseSettings()
    _check_settings(settings)
    display, camera = bench.display, bench.camera
    dn_max = (1 << display.bit_depth) - 1
    knots = settings.ramp(dn_max)
    nominal = nominal_curve(display)
    started, exposure_before = time.monotonic(), camera.exposure_us
    shown_before = display.current_frame().copy()
    patch = _Patch(bench, calibration, settings)
    total = len(knots) + len(LINEARITY_RUNGS) + 1
    done = [0]

    def step(name: str) -> None:
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError(
                f"display response cancelled after {done[0]} of {total} steps; run it again"
            )
        done[0] += 1
        if progress is not None:
            progress(done[0], total, name)

    try:
        step("reference exposure")
        reference = auto_exposure.auto_expose(
            camera, settings.reference_level, grab=lambda: show_and_grab(bench, patch.frame(dn_max))
        ).exposure_us
        slope, linearity, sweep = _linearity(patch, reference, dn_max, step)
        clipped = saturation_dn(camera.bit_depth) - linearity.black_level_dn
        ceiling = min(linearity.linear_limit_dn, clipped)
        low, high = camera.exposure_range_us
        rates, sigmas, exposures = [], [], {}
        for dn in knots:
            step(f"DN {dn}")
            # the longest rung whose predicted brightest pixel stays at the reference's level
            wanted = reference / max(float(nominal.radiance(dn)), 1e-12)
            rung = np.floor(np.log2(min(wanted, high) / reference))
            exposure = float(max(reference * 2.0**rung, low))
            while True:
                means, brightest = patch.signal(int(dn), exposure, settings.repeats)
                if brightest <= ceiling * 0.9 or exposure / 2 < low:
                    break
                exposure /= 2  # the true curve is brighter than the nominal one here
            rate = means / exposure
            rates.append(rate.mean())
            noise = patch.dark(exposure)[1] / np.sqrt(patch.mask.sum()) / exposure
            spread = rate.std(ddof=1) / np.sqrt(len(rate)) if len(rate) > 1 else 0.0
            sigmas.append(float(np.hypot(spread, noise)))
            exposures[int(dn)] = exposure
    finally:
        camera.set_exposure(exposure_before)
        display.show(shown_before)
    rates, sigmas = np.array(rates), np.array(sigmas)
    radiance = rates / rates[-1]
    sigma = radiance * np.hypot(sigmas / np.abs(rates), sigmas[-1] / rates[-1])
    keep = _monotone_knots(radiance, sigma)
    radiance[-1], sigma[-1] = 1.0, 0.0  # the normalisation point, by definition
    dn = knots[keep].astype(float)
    response = DisplayResponse(display.bit_depth, dn, radiance[keep], sigma[keep])
    statistics = {
        "knots": int(keep.sum()),
        "knots_left_out": [int(level) for level in knots[~keep]],
        "grabs": patch.grabs,
        "seconds": round(time.monotonic() - started, 2),
        "patch_camera_px": int(patch.mask.sum()),
        "deviation_from_nominal": response.deviation_from(nominal),
        "rate_dn_per_us_at_dn_max": slope,
        "linearity_sweep": sweep,
    }
    return ResponseMeasurement(response, linearity, reference, exposures, statistics)


def _monotone_knots(radiance: NDArray, sigma: NDArray) -> NDArray[np.bool_]:
    """Knots to keep: significantly above zero and each above every fainter one kept (noise at
    the faintest DN can invert neighbours); DN max always."""
    keep = radiance > MIN_SIGMAS * sigma
    keep[-1] = True
    highest = 0.0
    for i in np.flatnonzero(keep):
        if radiance[i] <= highest or (i < len(radiance) - 1 and radiance[i] >= 1.0):
            keep[i] = False
        else:
            highest = radiance[i]
    return keep
