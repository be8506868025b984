"""Radiometric validation on never-seen point sources and flat fields (issue 15, item 5).

Point sources at random sub-pixel positions (none on a calibration dot), compensated upstream by
the three-pixel split (paper section 5.3), and flat patches, at requested relative fluxes spread
log-uniformly over `flux_range` in a few bands: each band is one frame, exposed on a ladder of
powers of two of a reference so faint bands keep their signal (the camera is linear; rates are
DN/us). Each frame is shown through the display's nominal curve and, given a Radiometry, through
the measured response and emission map; the same targets in both, in one run. Measured on the
acquired, dark-subtracted frames: each source's box aperture (its predicted camera position,
`aperture_sigmas` of the widest spot) and each patch's mean over its image less a margin.
The flux error is measured / requested after one common scale per curve and kind (the unknown
absolute throughput: the median ratio).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench, DisplayCurve, Frame, OperationCancelledError
from retina_gui.core.calibration.acquisition import SPOT_TOLERANCE, Progress, show_and_grab
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.patterns import (
    ScreenRegion,
    predicted_camera_px,
    validation_targets,
    visible_region,
)
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.compensation.radiometric import emission_frame
from retina_gui.core.compensation.subpixel import render_point_sources
from retina_gui.core.compensation.validation import calibration_dots
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.radiometry import nominal_curve
from retina_gui.core.radiometry.measure_emission import spot_sigma
from retina_gui.core.radiometry.photometry import (
    box_sums,
    boxes_inside,
    camera_px,
    integral_image,
    patch_labels,
)
from retina_gui.core.radiometry.radiometric_file import Radiometry, check_radiometry_bench

KINDS = ("points", "flats")
NOMINAL, MEASURED = "nominal", "measured"
# the brightest frame's auto exposure: spots as the calibration's, the patches' 99.9th percentile
# (loosely: the rates are per us, a rung's exposure need only keep the frame lit and unsaturated)
AUTO_EXPOSURE = {
    "points": {"target_level": 0.6, "tolerance": SPOT_TOLERANCE, "criterion": "spots"},
    "flats": {"target_level": 0.6, "tolerance": SPOT_TOLERANCE, "criterion": "frame"},
}
MIN_SOURCES = 20  # per kind: fewer leave the p99 meaningless


@dataclass(frozen=True)
class RadiometricSettings:
    """What is shown: requested relative fluxes (of the display's maximum radiance per pixel)
    in `bands` log-uniform bands over `flux_range`, sources `spacing_px` apart, one flat patch of
    `patch_px` per `cell_px` cell measured `margin_px` inside its edges (screen px), `grabs`
    frames averaged per frame shown, `dark_frames` per exposure, the aperture's half-width in
    spot sigmas and the screen region (None: all the camera sees and the emission map holds)."""

    flux_range: tuple[float, float] = (0.01, 0.8)
    bands: int = 5
    spacing_px: float = 36.0
    cell_px: int = 48
    patch_px: int = 24
    margin_px: float = 6.0
    grabs: int = 2
    dark_frames: int = 2
    aperture_sigmas: float = 4.0
    region: ScreenRegion | None = None

    def check(self) -> None:
        low, high = self.flux_range
        if not 0 < low < high <= 1:
            raise RetinaError(f"flux_range must satisfy 0 < low < high <= 1, got {self.flux_range}")
        if self.bands < 1 or self.grabs < 1 or self.dark_frames < 1:
            raise RetinaError("bands, grabs and dark_frames must each be at least 1")
        if not 0 <= 2 * self.margin_px < self.patch_px < self.cell_px:
            raise RetinaError("flat patches need 2 margin_px < patch_px < cell_px")


@dataclass(frozen=True)
class RadiometricValidationRun:
    """Requested fluxes per kind, the relative flux errors per curve and kind, their statistics."""

    requested: dict[str, NDArray[np.float64]]
    errors: dict[str, dict[str, NDArray[np.float64]]]  # curve -> kind -> measured/requested - 1
    statistics: dict
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Frame:
    """One frame to grab: its kind, curve, flux band, the index of its targets (a point
    pattern's, a flat frame's band), its DN image and the exposure it is taken at."""

    kind: str
    curve: str
    band: int
    index: int
    image: NDArray
    exposure_us: float = 0.0


def _region(calibration: Calibration, radiometry: Radiometry | None) -> ScreenRegion:
    """The screen box the camera sees (nominal model, 8 px in), within the emission map if any."""
    region = visible_region(calibration.screen, calibration.camera, margin_px=8.0)
    emission = radiometry.emission if radiometry is not None else None
    if emission is None:
        return region
    rows, cols = emission.shape
    inside = ScreenRegion(
        max(region.x0, emission.x0 + 2.0),
        max(region.y0, emission.y0 + 2.0),
        min(region.x1, emission.x0 + cols - 3.0),
        min(region.y1, emission.y0 + rows - 3.0),
    )
    if inside.x1 <= inside.x0 or inside.y1 <= inside.y0:
        raise RetinaError(
            "the radiometry's emission map covers no screen pixel the camera sees; measure it "
            "on this calibration (`retina radiometry`)"
        )
    return inside


def _lit_region(width: int, height: int, radiometry: Radiometry | None) -> ScreenRegion:
    """Where a source may be shown: its split's pixels (1 px around) on the screen, in the map."""
    x0, y0, x1, y1 = 1.5, 1.5, width - 2.5, height - 2.5
    emission = radiometry.emission if radiometry is not None else None
    if emission is not None:
        rows, cols = emission.shape
        x0, y0 = max(x0, emission.x0 + 1.5), max(y0, emission.y0 + 1.5)
        x1, y1 = min(x1, emission.x0 + cols - 2.5), min(y1, emission.y0 + rows - 2.5)
    return ScreenRegion(x0, y0, x1, y1)


def _patches(region: ScreenRegion, settings: RadiometricSettings) -> list[tuple[int, int]]:
    """Top-left screen pixels of the flat patches: one centred in each whole cell."""
    cell, size = settings.cell_px, settings.patch_px
    x0, y0 = int(np.ceil(region.x0)), int(np.ceil(region.y0))
    columns = (int(np.floor(region.x1)) - x0 + 1) // cell
    rows = (int(np.floor(region.y1)) - y0 + 1) // cell
    offset = (cell - size) // 2
    return [
        (x0 + i * cell + offset, y0 + j * cell + offset)
        for j in range(rows)
        for i in range(columns)
    ]


def _flat_frame(
    corners: list[tuple[int, int]],
    levels: NDArray,
    size: int,
    curve: DisplayCurve,
    emission: NDArray[np.float32] | None,
    shape: tuple[int, int],
) -> NDArray:
    """Patches at relative levels through a curve, each pixel divided by its emission if given."""
    frame = np.zeros(shape, dtype=curve.dn_for(0.0).dtype)
    for (x, y), level in zip(corners, levels, strict=True):
        box = (slice(y, y + size), slice(x, x + size))
        wanted = level if emission is None else level / emission[box]
        if np.max(wanted) > 1.0 + 1e-9:
            raise RetinaError(
                f"a flat patch at {level:.3g} needs more than the display's maximum radiance on "
                "its faintest pixels; lower RadiometricSettings.flux_range"
            )
        frame[box] = curve.dn_for(wanted)
    return frame


def _area_magnification(calibration: Calibration, xy_screen: NDArray) -> NDArray[np.float64]:
    """Camera pixels per screen pixel (area) at these screen points: |det| of D's Jacobian."""
    step = np.array([[0.5, 0.0], [0.0, 0.5]])
    dx, dy = (
        camera_px(calibration, xy_screen + d) - camera_px(calibration, xy_screen - d) for d in step
    )
    return np.abs(dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0])


def _values(measured: dict, curve: str, kind: str, counts: dict[str, int]) -> NDArray:
    """A curve's measured fluxes of one kind, in the order requested."""
    return np.concatenate([measured[curve, kind, n] for n in range(counts[kind])] or [[]])


def _error_statistics(measured: NDArray, requested: NDArray) -> tuple[NDArray, dict]:
    """Relative errors after the one common scale (the median ratio) and their figures (%)."""
    ratio = measured / requested
    scale = float(np.median(ratio))
    error = ratio / scale - 1.0
    figures = {
        "count": int(error.size),
        "rms_percent": float(100 * np.sqrt(np.mean(error**2))),
        "p99_percent": float(100 * np.percentile(np.abs(error), 99)),
        "max_percent": float(100 * np.max(np.abs(error))),
        "scale": scale,
    }
    return error, figures


def _sources(
    calibration: Calibration,
    radiometry: Radiometry | None,
    region: ScreenRegion,
    settings: RadiometricSettings,
    n_points: int,
    seed: int,
    fluxes: Callable[[int, int], NDArray],
) -> tuple[list[NDArray], list[NDArray], list[NDArray], list[int]]:
    """Per point pattern: the targets (screen px, off the calibration dots), where the upstream
    compensation shows them (their split's pixels on the screen and the map), their requested
    fluxes and their band."""
    screen = calibration.screen
    lit_region = _lit_region(screen.width, screen.height, radiometry)
    dots, per_band = calibration_dots(calibration), -(-n_points // settings.bands)
    targets, shown, flux, band_of = [], [], [], []
    for band in range(settings.bands):
        for pattern in validation_targets(
            region, per_band, settings.spacing_px, exclude_px=dots, seed=seed * 1000 + band
        ):
            upstream = upstream_screen_px(calibration, pattern.dots_px)
            kept = lit_region.contains(upstream)
            targets.append(pattern.dots_px[kept])
            shown.append(upstream[kept])
            flux.append(fluxes(band, int(kept.sum())))
            band_of.append(band)
    count = sum(len(t) for t in targets)
    if count < MIN_SOURCES:
        raise RetinaError(
            f"only {count} sources can be shown in the screen region (at least {MIN_SOURCES} are "
            "needed); measure the emission map over the region the camera sees (`retina "
            "radiometry`)"
        )
    return targets, shown, flux, band_of


def _acquire(
    bench: Bench,
    frames: list[_Frame],
    settings: RadiometricSettings,
    edges: NDArray,
    measure: Callable[[_Frame, NDArray], NDArray],
    progress: Progress | None,
    cancel: threading.Event | None,
) -> tuple[dict, list[float]]:
    """Expose each kind's ladder from its brightest frame, grab every frame (darks once per
    exposure) and `measure` its dark-subtracted mean: {(curve, kind, index): DN/us}, exposures.
    The camera's exposure and the display are put back after."""
    camera, display = bench.camera, bench.display
    exposure_before, shown_before = camera.exposure_us, display.current_frame().copy()
    low, high = camera.exposure_range_us
    counter = {"done": 0, "total": 0}

    def shoot(image: NDArray) -> Frame:
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError(
                f"radiometric validation cancelled after {counter['done']} of "
                f"{counter['total'] or 'the'} frames; run it again"
            )
        return show_and_grab(bench, image)

    def grab(image: NDArray, step: str) -> NDArray[np.float64]:
        data = shoot(image).data.astype(np.float64)
        counter["done"] += 1
        if progress is not None:
            progress(counter["done"], counter["total"], step)
        return data

    try:
        # the brightest band's nominal frame sets each kind's ladder; patches first, a few rungs
        # below the camera's exposure where point sources are far above
        for kind in reversed(KINDS):
            ones = [f for f in frames if f.kind == kind]
            if not ones:
                continue
            brightest = max(ones, key=lambda f: f.band).image
            reference = auto_exposure.auto_expose(
                camera, grab=lambda image=brightest: shoot(image), **AUTO_EXPOSURE[kind]
            ).exposure_us
            for frame in ones:  # a rung per power of two the band is fainter than the top one
                rung = np.floor(np.log2(edges[-1] / edges[frame.band + 1]) + 1e-9)
                frame.exposure_us = float(np.clip(reference * 2.0**rung, low, high))
        exposures = sorted({f.exposure_us for f in frames})
        counter["total"] = len(frames) * settings.grabs + len(exposures) * settings.dark_frames
        darks, measured = {}, {}
        for frame in sorted(frames, key=lambda f: (KINDS.index(f.kind), -f.band)):
            camera.set_exposure(frame.exposure_us)
            if frame.exposure_us not in darks:
                blank = np.zeros_like(frame.image)
                darks[frame.exposure_us] = np.mean(
                    [grab(blank, "dark frame") for _ in range(settings.dark_frames)], axis=0
                )
            step = f"{frame.kind} band {frame.band + 1} of {settings.bands} ({frame.curve} curve)"
            image = np.mean([grab(frame.image, step) for _ in range(settings.grabs)], axis=0)
            flux = measure(frame, image - darks[frame.exposure_us])
            measured[frame.curve, frame.kind, frame.index] = flux / camera.exposure_us
    finally:
        camera.set_exposure(exposure_before)
        display.show(shown_before)
    return measured, exposures


def validate_radiometry(
    bench: Bench,
    calibration: Calibration,
    radiometry: Radiometry | None = None,
    n_points: int = 600,
    seed: int = 1,
    settings: RadiometricSettings | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    allow_other_bench: bool = False,
) -> RadiometricValidationRun:
    """Show never-seen point sources and flat patches at requested fluxes through the nominal
    curve (and the measured `radiometry`), acquire them and measure the flux errors. A
    calibration or radiometry of another bench is refused or warned about (in `warnings`);
    OperationCancelledError when `cancel` is set; the camera's exposure and the display are
    put back after."""
    settings = settings or RadiometricSettings()
    settings.check()
    warnings = check_calibration_bench(calibration, bench, allow_other_bench)
    if radiometry is not None:
        warnings += check_radiometry_bench(radiometry, bench)
    started = time.monotonic()
    screen, camera = calibration.screen, calibration.camera
    shape = (screen.height, screen.width)
    region = settings.region or _region(calibration, radiometry)
    nominal = nominal_curve(bench.display)
    curves: dict[str, DisplayCurve] = {NOMINAL: nominal}
    if radiometry is not None:
        curves[MEASURED] = radiometry.response
    edges = np.geomspace(*settings.flux_range, settings.bands + 1)
    rng = np.random.default_rng(seed)

    def fluxes(band: int, count: int) -> NDArray[np.float64]:  # log-uniform in the band
        return np.exp(rng.uniform(np.log(edges[band]), np.log(edges[band + 1]), count))

    # what is shown: point patterns and a frame of patches per band, through each curve
    targets, shown, flux, band_of = _sources(
        calibration, radiometry, region, settings, n_points, seed, fluxes
    )
    corners = _patches(region, settings)
    levels = [fluxes(band, len(corners)) for band in range(settings.bands)]
    emission = None if radiometry is None else emission_frame(radiometry, *shape[::-1])
    frames: list[_Frame] = []
    for name, curve in curves.items():
        applied = radiometry if name == MEASURED else None
        for n, band in enumerate(band_of):
            image, _ = render_point_sources(
                shown[n], flux[n], screen.width, screen.height, nominal, applied
            )
            frames.append(_Frame("points", name, band, n, image))
        for band in range(settings.bands if corners else 0):
            on = emission if name == MEASURED else None
            image = _flat_frame(corners, levels[band], settings.patch_px, curve, on, shape)
            frames.append(_Frame("flats", name, band, band, image))

    # where it is measured: source apertures, patch labels
    centres = [predicted_camera_px(t, screen, camera) for t in targets]
    size, margin = settings.patch_px, settings.margin_px
    inner = [
        ScreenRegion(x + margin, y + margin, x + size - 1 - margin, y + size - 1 - margin)
        for x, y in corners
    ]
    labels = patch_labels(calibration, inner).ravel()
    label_count = np.bincount(labels, minlength=len(corners) + 1)[1:]
    whole = label_count >= 0.5 * np.median(label_count) if corners else label_count > 0
    # a patch's light per screen pixel: its mean per camera pixel x camera pixels per screen pixel
    centre = np.array(corners, dtype=np.float64).reshape(-1, 2) + (size - 1) / 2
    per_pixel = _area_magnification(calibration, centre) / np.maximum(label_count, 1)
    aperture: list[int] = []

    def measure(frame: _Frame, image: NDArray) -> NDArray[np.float64]:
        if frame.kind == "flats":
            sums = np.bincount(labels, weights=image.ravel(), minlength=len(corners) + 1)
            return np.where(whole, sums[1:] * per_pixel, np.nan)
        where = centres[frame.index]
        if not aperture:  # the brightest band's spots size the apertures
            sigma = np.percentile(spot_sigma(image, where), 99)
            aperture.append(int(np.ceil(settings.aperture_sigmas * sigma)))
        inside = boxes_inside(where, aperture[0], camera.width, camera.height)
        out = np.full(len(where), np.nan)
        out[inside] = box_sums(integral_image(image), where[inside], aperture[0])
        return out

    measured, exposures = _acquire(bench, frames, settings, edges, measure, progress, cancel)

    requested = {"points": np.concatenate(flux), "flats": np.concatenate(levels)}
    counts = {"points": len(targets), "flats": settings.bands if corners else 0}
    errors: dict[str, dict[str, NDArray]] = {}
    statistics: dict = {"region_px": [region.x0, region.y0, region.x1, region.y1]}
    for name in curves:
        errors[name], statistics[name] = {}, {}
        for kind in KINDS:
            values = _values(measured, name, kind, counts)
            good = np.isfinite(values)
            if good.sum() < MIN_SOURCES:
                raise RetinaError(
                    f"only {int(good.sum())} {kind} were measured (at least {MIN_SOURCES} are "
                    "needed); give more points or a larger screen region"
                )
            errors[name][kind], statistics[name][kind] = _error_statistics(
                values[good], requested[kind][good]
            )
    for kind in KINDS:  # the measured ones (the same for every curve: apertures in the frame)
        requested[kind] = requested[kind][np.isfinite(_values(measured, NOMINAL, kind, counts))]
    statistics.update(
        aperture_camera_px=2 * aperture[0] + 1,
        flux_range=list(settings.flux_range),
        bands=settings.bands,
        exposures_us=exposures,
        seconds=round(time.monotonic() - started, 2),
    )
    return RadiometricValidationRun(requested, errors, statistics, warnings)
