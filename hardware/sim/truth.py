"""The grading API: the simulated bench's truth, for tests and graders only.

Calibration and compensation code must never call this (it reads the twin's hidden errors).
Coordinates follow OpenCV: pixel (x, y), origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import numpy as np

from hardware.base import Bench, HardwareError
from hardware.sim.camera import SimCamera
from hardware.sim.radiometer import watts_per_rate
from hardware.sim.twin import SimTwin


def _twin(bench: Bench) -> SimTwin:
    if not isinstance(bench.camera, SimCamera):
        raise HardwareError(
            f"bench '{bench.name}' is not simulated: truth exists only for the simulated bench "
            "(open a sim profile)"
        )
    return bench.camera._twin


def _points(xy: np.ndarray, what: str) -> np.ndarray:
    points = np.asarray(xy, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
        raise HardwareError(f"{what} must be a finite (N, 2) array of (x, y) pixels")
    return points


def screen_to_camera(bench: Bench, xy_screen_px: np.ndarray) -> np.ndarray:
    """True camera pixel (x, y) of each screen pixel position, in the bench's current state."""
    return _twin(bench).model().screen_to_camera(_points(xy_screen_px, "xy_screen_px"))


def camera_to_screen(bench: Bench, xy_camera_px: np.ndarray) -> np.ndarray:
    """Screen pixel position seen at each camera pixel (the inverse of screen_to_camera)."""
    return _twin(bench).model().camera_to_screen(_points(xy_camera_px, "xy_camera_px"))


def screen_to_camera_los(bench: Bench, xy_screen_px: np.ndarray) -> np.ndarray:
    """True LoS (N, 3), third component 1, in the camera frame: what an ideal camera measures."""
    return _twin(bench).model().screen_to_camera_los(_points(xy_screen_px, "xy_screen_px"))


def spot_sigma_px(bench: Bench, xy_screen_px: np.ndarray) -> np.ndarray:
    """Gaussian sigma (camera px) of the spot of each screen point: design spot plus defocus."""
    model = _twin(bench).model()
    points = _points(xy_screen_px, "xy_screen_px")
    return model.spot_sigma_px(points, model.screen_to_camera(points))


def transmission(bench: Bench, xy_screen_px: np.ndarray) -> np.ndarray:
    """Share of the camera pupil each screen point's light reaches (1: no vignetting)."""
    return _twin(bench).model().transmission(_points(xy_screen_px, "xy_screen_px"))


def emission(bench: Bench, xy_screen_px: np.ndarray) -> np.ndarray:
    """Relative emission of the screen pixels at these positions (the panel's fixed pattern)."""
    return _twin(bench).emission(_points(xy_screen_px, "xy_screen_px"))


def display_response(bench: Bench, dn: np.ndarray | float) -> np.ndarray:
    """The panel's true relative radiance at these DN (1 at DN max), brightness aside."""
    twin = _twin(bench)
    level = np.asarray(dn, dtype=np.float64) / ((1 << bench.display.bit_depth) - 1)
    if not np.all(np.isfinite(level)) or np.any(level < 0) or np.any(level > 1):
        raise HardwareError("dn must be finite display levels in 0..DN max")
    return level**twin._true_gamma


def pupil_power_w(bench: Bench, frame: np.ndarray, brightness: float = 1.0) -> float:
    """The optical power (W) a display frame sends into the camera pupil: every lit pixel's true
    radiance, emission and exact vignetting (no dark offset, no noise: what the twin's power
    meter reads once zeroed, on average)."""
    twin = _twin(bench)
    rows, cols = np.nonzero(frame)
    xy = np.column_stack([cols, rows]).astype(np.float64)
    rate = twin.radiance_rate(frame[rows, cols], bench.display.bit_depth).astype(np.float64)
    rate *= twin._emission[rows, cols] * twin.model().transmission(xy)
    return float(brightness * rate.sum() * watts_per_rate())


def visible_from(bench: Bench, shown_s: float) -> float:
    """When a frame shown at simulated time shown_s lights the twin's panel (the next refresh
    tick plus the panel's latency): the display-to-camera latency is this minus shown_s."""
    _twin(bench)
    return bench.display.visible_from(shown_s)


def last_exposed(bench: Bench) -> tuple[tuple[int, float], ...]:
    """What the last grab integrated: (display frame counter, share of the exposure) of each
    scene on the panel during it; one pair with share 1 for a pure frame."""
    _twin(bench)
    return bench.camera.last_exposed


def hidden_errors(bench: Bench) -> dict:
    """The drawn facility errors, in JSON-friendly form (degrees, mm, arcsec per deg C)."""
    e = _twin(bench)._errors
    to_arcsec = np.degrees(1.0) * 3600
    return {
        "screen_rotation_deg": float(np.degrees(e.screen_rotation_rad)),
        "screen_decentre_mm": e.screen_decentre_mm.tolist(),
        "screen_tilt_deg": np.degrees(e.screen_tilt_rad).tolist(),
        "relay_decentre_mm": e.relay_decentre_mm.tolist(),
        "relay_tilt_deg": np.degrees(e.relay_tilt_rad).tolist(),
        "collimator_decentre_mm": e.collimator_decentre_mm.tolist(),
        "collimator_tilt_deg": np.degrees(e.collimator_tilt_rad).tolist(),
        "camera_decentre_mm": e.camera_decentre_mm.tolist(),
        "camera_rotation_deg": np.degrees(e.camera_rotation_rad).tolist(),
        "placement_mm": dict(e.placement_mm),
        "distortion_k1_k2_p1_p2": e.distortion.tolist(),
        "thermal_arcsec_per_c": (e.thermal_los_rad_per_c * to_arcsec).tolist(),
        "intrinsics_residual": e.intrinsics_residual.tolist(),
        "display_gamma": _twin(bench)._true_gamma,
        "ripple_wavevectors_per_field": e.ripple.wavevectors.tolist(),
        "ripple_phases_rad": e.ripple.phases_rad.tolist(),
        "ripple_amplitudes_arcsec": (e.ripple.amplitudes_rad * to_arcsec).tolist(),
        "emission_rms": e.emission_rms,
        "jitter_arcsec": e.jitter_rad * to_arcsec,
        "spot_jitter_arcsec": e.spot_jitter_rad * to_arcsec,
        # each lens element's own mounting (traced twins): decentre x, y mm, tilt x, y deg, axial mm
        "element_mountings": [
            [*row[:2], *np.degrees(row[2:4]), row[4]] for row in e.elements.tolist()
        ],
    }
