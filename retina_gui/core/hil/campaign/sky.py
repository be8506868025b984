"""Sky campaign frames (paper section 6.1): frame k's attitude, the catalogue stars it puts in the
camera's field at their flux, the compensated display frame, and the frame's evaluation by the
reference star tracker, scored against the attitude truth.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from hardware.base import Bench, Display, RadiometricCurve
from hardware.display_base import MIN_BRIGHTNESS
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.spec import CampaignSpec
from retina_gui.core.hil.pupil_irradiance import measure_pupil_irradiance
from retina_gui.core.hil.scenes import StarField
from retina_gui.core.hil.sky import (
    StarCatalogue,
    StarTracker,
    exposure_attitudes,
    frame_score,
    from_ra_dec_roll,
    load_attitude_file,
    load_hipparcos,
    load_user_catalogue,
    random_attitude,
)
from retina_gui.core.hil.sky.field import close_doubles, stars_in_field
from retina_gui.core.hil.sky_scene import (
    OFF_SCREEN,
    OFF_SENSOR,
    TOO_FAINT,
    SkyRadiometry,
    SkyScene,
    camera_zero_point,
    measure_pixel_response,
    sky_scene,
)
from retina_gui.core.hil.stars import star_errors
from retina_gui.core.imaging.centroids import Spots
from retina_gui.core.imaging.windowed import windowed_centroids

FIELD_GROW_PX = 40.0  # stars this far off the sensor are drawn too (a track may enter it)


@dataclass(frozen=True)
class SkyFrame:
    """Frame k of a sky campaign: its true attitude (mid-exposure), its stars and the scene."""

    attitude: Rotation  # ICRS -> camera
    rows: NDArray[np.intp]  # catalogue rows of the stars drawn
    magnitude: NDArray[np.float64]
    double: NDArray[np.bool_]
    scene: SkyScene
    screen_xy_px: NDArray[np.float64]  # intended screen pixel of each star (K_s), NaN if behind

    def star_field(self) -> StarField:
        """The shown stars that are no double, as a screen star field (their compensation is
        measured like any star field's)."""
        keep = self.scene.shown & ~self.double
        return StarField(self.screen_xy_px[keep], self.magnitude[keep], np.ones(int(keep.sum())))


def sky_catalogue(spec: CampaignSpec) -> StarCatalogue:
    """The campaign's catalogue at its epoch, down to its magnitude limit."""
    sky = spec.sky
    if sky.catalogue == "hipparcos":
        return load_hipparcos(sky.magnitude_limit, sky.epoch)
    return load_user_catalogue(sky.catalogue, sky.epoch, sky.magnitude_limit)


def pupil_reading(bench: Bench, spec: CampaignSpec) -> float | None:
    """A full-scale pixel's irradiance at the pupil (W/m^2, the bench's power meter, at the
    display's present brightness) when the spec's zero point is in W/m^2; else None."""
    if spec.sky.zero_point_w_m2 is None:
        return None
    return measure_pupil_irradiance(bench).w_m2_per_pixel


def sky_radiometry(
    bench: Bench, spec: CampaignSpec, response: float, pupil_w_m2_per_pixel: float | None = None
) -> SkyRadiometry:
    """The spec's zero point (or the camera's, from its pupil) and the display's response. A zero
    point in W/m^2 at the pupil is carried to the camera by the bench's power meter: a pixel's
    `response` e-/us there against its irradiance at the pupil (`pupil_w_m2_per_pixel`, measured
    now when not given; both at the display's present brightness), so no quantum efficiency is
    assumed."""
    zero_point = spec.sky.zero_point_e_per_s
    if spec.sky.zero_point_w_m2 is not None:
        if pupil_w_m2_per_pixel is None:
            pupil_w_m2_per_pixel = pupil_reading(bench, spec)
        zero_point = spec.sky.zero_point_w_m2 * response * 1e6 / pupil_w_m2_per_pixel
    elif zero_point is None:
        preset = bench.camera.preset
        zero_point = camera_zero_point(preset.focal_length_mm, preset.f_number, spec.sky.qe)
    return SkyRadiometry(zero_point, response)


@dataclass(frozen=True)
class SkyDisplay:
    """The display's luminance setting for a sky campaign, its pixel response there and, for a
    zero point in W/m^2, the power meter's reading of a pixel there (both recorded: a resumed
    campaign draws its stars at the fluxes of the first run)."""

    brightness: float  # of full
    pixel_response_e_per_us: float
    pupil_w_m2_per_pixel: float | None = None


def sky_display(
    bench: Bench,
    calibration: Calibration,
    spec: CampaignSpec,
    catalogue: StarCatalogue,
    recorded: SkyDisplay | None = None,
) -> SkyDisplay:
    """Set the display for the campaign's sky and measure its response there: the recorded
    setting on resume; else the spec's brightness, or ("auto") on a display with a brightness
    control the level at which the sky's brightest star takes one pixel's full scale, so its
    faintest stars get as many DN levels as the display has (section 6.1's fluxes, rendered)."""
    display = bench.display
    if recorded is not None:
        display.set_brightness(recorded.brightness)
        return recorded
    level = spec.sky.display_brightness
    if level is None and display.brightness_control and len(catalogue):
        display.set_brightness(1.0)
        full = sky_radiometry(bench, spec, measure_pixel_response(bench, calibration))
        brightest = float(full.display_flux([catalogue.magnitudes.min()])[0])
        level = float(np.clip(np.ceil(100 * brightest) / 100, MIN_BRIGHTNESS, 1.0))
    if level is not None:
        display.set_brightness(level)
    response = measure_pixel_response(bench, calibration)
    return SkyDisplay(display.brightness, response, pupil_reading(bench, spec))


@contextmanager
def brightness_kept(display: Display) -> Iterator[None]:
    """The display's brightness put back after the block: a campaign leaves the bench as it
    found it (a calibration after it sees the same panel)."""
    before = display.brightness
    try:
        yield
    finally:
        if display.brightness != before:
            display.set_brightness(before)


class SkyCampaign:
    """What a sky campaign's frames share: the catalogue, the attitudes, the radiometry and the
    reference tracker, built once."""

    def __init__(
        self,
        calibration: Calibration,
        spec: CampaignSpec,
        radiometry: SkyRadiometry,
        curve: RadiometricCurve,
        catalogue: StarCatalogue | None = None,
    ) -> None:
        attitudes = spec.attitudes
        self.calibration, self.spec, self.radiometry, self.curve = (
            calibration,
            spec,
            radiometry,
            curve,
        )
        self.catalogue = catalogue if catalogue is not None else sky_catalogue(spec)
        self._file = (
            load_attitude_file(attitudes.file, spec.frames) if attitudes.source == "file" else None
        )
        self._start = from_ra_dec_roll(*attitudes.start_ra_dec_roll_deg)
        self.tracker = StarTracker(self.catalogue, calibration.camera)

    def attitudes(self, index: int, exposure_us: float) -> Rotation:
        """Frame `index`'s attitudes over its exposure (one for a still frame); the middle one
        is its truth."""
        attitudes = self.spec.attitudes
        if attitudes.source == "random":
            return Rotation.concatenate([random_attitude(self.spec.seed, index)])
        if attitudes.source == "file":
            return Rotation.concatenate([self._file[index]])
        return exposure_attitudes(
            self._start,
            attitudes.rate_deg_s,
            attitudes.interval_s,
            index,
            exposure_us * 1e-6,
            attitudes.substeps,
        )

    def frame(self, index: int, exposure_us: float) -> SkyFrame:
        """Frame `index`: the stars in the field at its attitude, compensated, in display DN."""
        calibration, spec = self.calibration, self.spec
        track = self.attitudes(index, exposure_us)
        truth = track[len(track) // 2]
        rows = stars_in_field(self.catalogue, truth, calibration.camera, -FIELD_GROW_PX)
        vectors = self.catalogue.vectors[rows]
        los = np.stack([attitude.apply(vectors) for attitude in track], axis=1)  # (N, S, 3)
        flux = self.radiometry.display_flux(self.catalogue.magnitudes[rows])
        scene = sky_scene(calibration, los, flux, spec.compensation, self.curve)
        mid = los[:, len(track) // 2]
        screen_xy = np.full((len(rows), 2), np.nan)
        ahead = mid[:, 2] > 1e-6
        screen_xy[ahead] = calibration.screen.pixels(mid[ahead, :2] / mid[ahead, 2:])
        seen = np.all(np.isfinite(scene.intended_px), axis=1)
        double = np.zeros(len(rows), bool)
        double[seen] = close_doubles(scene.intended_px[seen], spec.sky.double_separation_px)
        return SkyFrame(truth, rows, self.catalogue.magnitudes[rows], double, scene, screen_xy)

    def truth(self, frame: SkyFrame) -> dict[str, Any]:
        """The frame's truth, JSON-able: the attitude (scalar-last quaternion) and each star."""
        scene = frame.scene
        stars = [
            {
                "id": int(self.catalogue.ids[row]),
                "camera_xy_px": None if np.isnan(x) else [float(x), float(y)],
                "magnitude": float(frame.magnitude[i]),
                "state": str(scene.state[i]),
                "double": bool(frame.double[i]),
                "saturated": bool(scene.saturated[i]),
                "flux_ratio": None if np.isnan(r) else float(r),
            }
            for i, (row, (x, y), r) in enumerate(
                zip(frame.rows, scene.intended_px, scene.flux_ratio, strict=True)
            )
        ]
        return {
            "attitude_icrs_to_camera_quat": frame.attitude.as_quat().tolist(),
            "stars": stars,
        }

    def measure(self, frame: SkyFrame, data: NDArray, bits: int, spots: Spots) -> dict[str, Any]:
        """The reference tracker's solution of the frame and its score against the truth, then
        the star centroid errors (shown stars, doubles left out); a frame whose stars cannot be
        associated keeps its solution and says why in `measurement_error`. The spots' positions
        are refined to windowed centroids first (a faint star's box centroid carries the noise of
        its whole box), whose noise weighs the tracker's solution."""
        windowed = windowed_centroids(data, spots)
        spots = windowed.spots
        order = np.argsort(-spots.flux_dn, kind="stable")
        solution = self.tracker.solve(
            spots.xy_px[order], spots.flux_dn[order], windowed.sigma_px[order]
        )
        score = frame_score(frame.attitude, solution.attitude if solution.solved else None)
        matched = np.full(len(spots), -1, np.int64)
        matched[order] = solution.matched_ids
        scene = frame.scene
        counts = {
            "stars_in_field": int(np.sum(scene.state != OFF_SENSOR)),
            "stars_shown": int(scene.shown.sum()),
            "stars_saturated": int(scene.saturated.sum()),
            "stars_too_faint": int(np.sum(scene.state == TOO_FAINT)),
            "stars_off_screen": int(np.sum(scene.state == OFF_SCREEN)),  # sensor coverage
            "doubles": int(np.sum(frame.double & scene.shown)),
            "spots": len(spots),
        }
        result: dict[str, Any] = {
            "solution": {
                "attitude_icrs_to_camera_quat": solution.attitude.as_quat().tolist()
                if solution.solved
                else None,
                "matched_ids": matched.tolist(),
                "n_matched": int(solution.n_matched),
            }
            | score.as_dict(),
            "statistics": counts,
            "errors_arcsec": [],
            "errors_px": [],
        }
        try:
            errors = star_errors(self.calibration, frame.star_field(), data, bits, spots)
        except RetinaError as error:
            return result | {"measurement_error": str(error)}
        return result | {
            "statistics": errors.statistics | counts,
            "errors_arcsec": errors.error_arcsec.tolist(),
            "errors_px": np.linalg.norm(errors.error_px, axis=1).tolist(),
        }
