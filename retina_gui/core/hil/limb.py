"""The Moon's limb on the camera frame, measured as in optical navigation (paper section 6.2).

Scan lines parallel to the Sun direction run from the sky into the lit limb; each edge is the
maximum of the smoothed gradient, corrected for the frame's blur; an ellipse is fitted with
iterative trimming, and each point's offset from the intended limb (the scene's truth ellipse
through the calibration) is reported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.calibration.statistics import angular_error_arcsec, summary
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.scenes import Ellipse, MoonScene, fit_ellipse
from retina_gui.core.imaging.centroids import MAD_TO_SIGMA

LIMB_LINES = 181  # scan lines parallel to the Sun direction across the lit limb
LIMB_SPAN = 0.9  # they cross the disc within this fraction of its radius of the Sun line
LIMB_SEARCH_PX = 15.0  # each line searches this far either side of the predicted limb
LIMB_STEP_PX = 0.25  # sampling step along a line
LIMB_SIGMA_PX = 1.0  # Gaussian smoothing of the gradient
LIMB_MIN_SNR = 5.0  # an edge's step must stand this many sky noise sigmas above the sky
LIMB_MIN_CONTRAST = 0.3  # an edge is kept when its step is this fraction of the median step
LIMB_MIN_POINTS = 12
LIMB_FIT_ROUNDS = 10
LIMB_REJECT_MAD = 3.5  # points beyond this many robust sigmas of the fit are outliers...
LIMB_REJECT_FLOOR_PX = 0.1  # ...but never closer than this to it
LIMB_TRUTH_POINTS = 720
LIMB_MAX_BLUR_PX = 4.0  # the largest edge blur (Gaussian sigma, camera px) the model tries
LIMB_BLUR_STEP_PX = 0.25


@dataclass(frozen=True)
class LimbFit:
    """Limb edge points found in a frame and the ellipse fitted robustly to them."""

    points_px: NDArray[np.float64]  # (N, 2) sub-pixel edge points, one per scan line that found one
    inliers: NDArray[np.bool_]  # (N,) the points the ellipse was fitted to
    ellipse: Ellipse
    blur_sigma_px: float | None  # the frame's edge blur, when the edges were corrected for it


@dataclass(frozen=True)
class ScanLines:
    """Scan lines parallel to the Sun direction, from the sky on the Sun side inwards."""

    origin_px: NDArray[np.float64]  # (N, 2) where each line meets the predicted limb
    sun: NDArray[np.float64]  # (2,) unit image direction towards the Sun
    inward_px: NDArray[np.float64]  # (M,) sample positions along the lines from the origins

    def samples(self) -> NDArray[np.float64]:
        """(N, M, 2) sample points."""
        return self.origin_px[:, None, :] - self.inward_px[None, :, None] * self.sun

    def points(self, along_px: NDArray) -> NDArray[np.float64]:
        """(N, 2) points at distances along_px (N,) from the first sample of each line."""
        return self.origin_px - (along_px + self.inward_px[0])[:, None] * self.sun


def scan_lines(predicted: Ellipse, sun_angle_deg: float, n_lines: int = LIMB_LINES) -> ScanLines:
    """Lines crossing the predicted disc within LIMB_SPAN of its radius either side of the Sun
    line, each searching LIMB_SEARCH_PX either side of the predicted limb (section 6.2)."""
    sun = np.array([np.cos(np.radians(sun_angle_deg)), np.sin(np.radians(sun_angle_deg))])
    across = np.array([-sun[1], sun[0]])
    radius = float(predicted.radius_towards(np.radians(sun_angle_deg)))
    offset = np.linspace(-LIMB_SPAN, LIMB_SPAN, n_lines) * radius
    depth = np.sqrt(radius**2 - offset**2)  # where each line meets the predicted limb
    inward = np.arange(-LIMB_SEARCH_PX, LIMB_SEARCH_PX + LIMB_STEP_PX / 2, LIMB_STEP_PX)
    origin = predicted.centre_px + offset[:, None] * across + depth[:, None] * sun
    return ScanLines(origin, sun, inward)


def sample_profiles(image: NDArray, lines: ScanLines, interpolation: int) -> NDArray[np.float64]:
    """(N, M) profiles of `image` along the scan lines."""
    samples = lines.samples()
    return cv2.remap(
        np.asarray(image, dtype=np.float32),
        samples[..., 0].astype(np.float32),
        samples[..., 1].astype(np.float32),
        interpolation,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)


def gradient_edges(profile: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Per profile: the edge (px from the first sample, the Gaussian-smoothed gradient's maximum to
    sub-pixel by a parabola through its three samples), its length (step / peak gradient,
    sqrt(2 pi) sigma for a blurred step), the peak's sample index and its curvature."""
    gradient = gaussian_filter1d(profile, LIMB_SIGMA_PX / LIMB_STEP_PX, axis=1, order=1)
    peak = np.clip(np.argmax(gradient, axis=1), 1, profile.shape[1] - 2)
    rows = np.arange(len(profile))
    g0, g1, g2 = gradient[rows, peak - 1], gradient[rows, peak], gradient[rows, peak + 1]
    curvature = g0 - 2 * g1 + g2
    edge = (peak + 0.5 * (g0 - g2) / np.where(curvature < 0, curvature, -1.0)) * LIMB_STEP_PX
    step = np.percentile(profile, 95, axis=1) - np.percentile(profile, 5, axis=1)
    length = step / np.where(g1 > 0, g1 / LIMB_STEP_PX, np.inf)
    return edge, length, peak, curvature


def limb_edges(frame: NDArray, lines: ScanLines) -> tuple[NDArray, NDArray, NDArray]:
    """Edges of the lit limb along the scan lines: distances along them, edge lengths and which
    lines found one (the step stands out of the sky's noise and is not much weaker than most).

    The lines run from the sky on the Sun side, so the rise they meet is the lit limb and never
    the terminator. The gradient maximum is the edge of a blurred step whatever the blur (a
    half-level crossing moves with the blur wherever the disc is not flat).
    """
    profile = sample_profiles(frame, lines, cv2.INTER_CUBIC)
    edge, length, peak, curvature = gradient_edges(profile)
    window = int(round(3 * LIMB_SIGMA_PX / LIMB_STEP_PX))
    index = np.arange(profile.shape[1])[None, :]
    outside = np.where(index < np.maximum(peak - window, 1)[:, None], profile, np.nan)
    sky = np.nanmedian(outside, axis=1)
    # the sky's robust noise, never below the quantisation of whole DN (1 / sqrt(12))
    noise = np.maximum(
        MAD_TO_SIGMA * np.nanmedian(np.abs(outside - sky[:, None]), axis=1), 12**-0.5
    )
    near = np.clip(peak[:, None] + np.arange(window + 1), 0, profile.shape[1] - 1)
    contrast = profile[np.arange(len(profile))[:, None], near].max(axis=1) - sky
    valid = (peak > 2 * window) & (curvature < 0) & (contrast > LIMB_MIN_SNR * noise)
    if valid.any():
        valid &= contrast > LIMB_MIN_CONTRAST * np.median(contrast[valid])
    return edge, length, valid


def limb_crossings(limb: Ellipse, lines: ScanLines) -> NDArray[np.float64]:
    """Distance along each scan line, from its first sample, to where it crosses the ellipse."""
    outside = limb.radial_offset(lines.samples().reshape(-1, 2)).reshape(len(lines.origin_px), -1)
    k = np.clip(np.argmax(outside < 0, axis=1), 1, outside.shape[1] - 1)
    rows = np.arange(len(outside))
    before, after = outside[rows, k - 1], outside[rows, k]
    return (k - 1 + before / (before - after)) * LIMB_STEP_PX


def edge_bias(
    scene: Callable[[NDArray], NDArray], lines: ScanLines, limb: Ellipse, frame_length_px: float
) -> tuple[NDArray[np.float64], float]:
    """What the edge detector reports beyond the true limb on the scene's own image (N,),
    blurred (2-D Gaussian) until its edges are as long as the frame's; and that blur sigma (px).

    A gibbous Moon's bright rim, spread by the blur, moves the gradient maximum outwards; the
    scene model (the intended image at frame pixels) says by how much.
    """
    samples = lines.samples()
    margin = int(np.ceil(4 * LIMB_MAX_BLUR_PX)) + 2
    low = np.floor(samples.reshape(-1, 2).min(axis=0)).astype(int) - margin
    high = np.ceil(samples.reshape(-1, 2).max(axis=0)).astype(int) + margin
    grid = np.stack(np.mgrid[low[1] : high[1] + 1, low[0] : high[0] + 1][::-1], axis=-1)
    patch = scene(grid.astype(np.float64)).astype(np.float32)
    local = ScanLines(lines.origin_px - low, lines.sun, lines.inward_px)
    true_edge = limb_crossings(limb, lines)
    sigmas = np.arange(0.0, LIMB_MAX_BLUR_PX + LIMB_BLUR_STEP_PX / 2, LIMB_BLUR_STEP_PX)
    biases, lengths = [], []
    for sigma in sigmas:  # a few candidate blurs of one small patch, each vectorised
        blurred = cv2.GaussianBlur(patch, (0, 0), sigma) if sigma else patch
        edge, length, *_ = gradient_edges(sample_profiles(blurred, local, cv2.INTER_CUBIC))
        biases.append(edge - true_edge)
        lengths.append(np.median(length))
    sigma = float(np.interp(frame_length_px, lengths, sigmas))  # lengths grow with the blur
    upper = int(np.clip(np.searchsorted(sigmas, sigma), 1, len(sigmas) - 1))
    weight = (sigma - sigmas[upper - 1]) / (sigmas[upper] - sigmas[upper - 1])
    return (1 - weight) * biases[upper - 1] + weight * biases[upper], sigma


def fit_limb(
    frame: NDArray,
    predicted: Ellipse,
    sun_angle_deg: float,
    scene: Callable[[NDArray], NDArray] | None = None,
) -> LimbFit:
    """The lit limb's edge points and the ellipse through them, outliers trimmed iteratively
    (refit on the points within LIMB_REJECT_MAD robust sigmas of the last fit).

    With `scene` (intensity of the intended scene at frame pixels (..., 2), whose limb is
    `predicted`), each edge is corrected by the detector's response to the scene's own profile
    blurred like the frame (edge_bias).
    """
    lines = scan_lines(predicted, sun_angle_deg)
    edge, length, valid = limb_edges(frame, lines)
    if valid.sum() < LIMB_MIN_POINTS:
        raise RetinaError(
            f"only {valid.sum()} limb edge points found in the camera frame; check the exposure, "
            "the calibration and that the Moon is in view"
        )
    blur = None
    if scene is not None:
        bias, blur = edge_bias(scene, lines, predicted, float(np.median(length[valid])))
        edge = edge - bias
    points = lines.points(edge)[valid]  # one point per scan line that found its edge
    inliers = np.ones(len(points), dtype=bool)
    for _ in range(LIMB_FIT_ROUNDS):
        ellipse = fit_ellipse(points[inliers])
        residual = ellipse.radial_offset(points)
        spread = MAD_TO_SIGMA * np.median(np.abs(residual[inliers]))
        keep = np.abs(residual) <= max(LIMB_REJECT_MAD * spread, LIMB_REJECT_FLOOR_PX)
        if np.array_equal(keep, inliers) or keep.sum() < LIMB_MIN_POINTS:
            break
        inliers = keep
    return LimbFit(points, inliers, fit_ellipse(points[inliers]), blur)


@dataclass(frozen=True)
class LimbErrors:
    """The acquired Moon limb against the intended one, in the camera frame."""

    limb_px: NDArray[np.float64]  # the edge points the limb ellipse was fitted to (N, 2)
    offset_px: NDArray[np.float64]  # their signed distance from the intended limb (+ outwards)
    offset_arcsec: NDArray[np.float64]  # the same as an angle (signed)
    truth: Ellipse  # the intended limb in the camera
    fitted: Ellipse  # the ellipse fitted to the acquired limb
    statistics: dict


def camera_limb(calibration: Calibration, moon: MoonScene) -> tuple[Ellipse, float]:
    """The intended limb in the camera frame (the truth limb through K_s^-1 and the camera) and
    the image direction of the Sun there (degrees from +x towards +y)."""
    screen, camera = calibration.screen, calibration.camera
    limb = project_distorted(screen.los(moon.limb.points(LIMB_TRUTH_POINTS)), camera)
    psi = np.radians(moon.sun_position_angle_deg)
    towards = moon.limb.centre_px + 0.5 * moon.limb.radii_px[1] * np.array(
        [np.cos(psi), np.sin(psi)]
    )
    centre, sunward = project_distorted(screen.los([moon.limb.centre_px, towards]), camera)
    return fit_ellipse(limb), float(np.degrees(np.arctan2(*(sunward - centre)[::-1])))


def intended_scene(calibration: Calibration, image: NDArray) -> Callable[[NDArray], NDArray]:
    """The intended screen image as the camera should see it: the intensity of the screen pixel
    (a uniform square, as the display shows it) each camera pixel position looks at."""
    screen, camera = calibration.screen, calibration.camera
    source = np.asarray(image, dtype=np.float64)

    def at(xy_camera_px: NDArray) -> NDArray[np.float64]:
        xy = screen.pixels(camera_los(xy_camera_px.reshape(-1, 2), camera))
        col, row = np.rint(xy).astype(np.int64).T
        shown = (col >= 0) & (col < screen.width) & (row >= 0) & (row < screen.height)
        seen = np.zeros(len(xy))
        seen[shown] = source[row[shown], col[shown]]
        return seen.reshape(xy_camera_px.shape[:-1])

    return at


def limb_shift(offset_px: NDArray, outward: NDArray) -> dict[str, list[float] | float]:
    """The intended limb's shift that best explains the offsets with the Moon's shape known,
    least squares of offset_i = n_i . dc (the centre a limb navigation fit of the known ellipse
    finds), and the radius change of the fit that frees the radius too (offset_i = n_i . dc +
    dr). A lit arc of half the limb leaves dc along the Sun and dr nearly one unknown: freed,
    they trade 0.5 px for 0.5 px while the edge stays put, so the centre is the known-shape one."""
    (dx, dy), *_ = np.linalg.lstsq(outward, offset_px, rcond=None)
    design = np.column_stack([outward, np.ones(len(outward))])
    *_, dr = np.linalg.lstsq(design, offset_px, rcond=None)[0]
    return {"centre_shift_px": [float(dx), float(dy)], "radius_change_px": float(dr)}


def limb_errors(calibration: Calibration, moon: MoonScene, frame: NDArray) -> LimbErrors:
    """Fit the acquired lit limb (fit_limb) and compare it with the intended limb ellipse."""
    truth, sun_angle_deg = camera_limb(calibration, moon)
    fit = fit_limb(frame, truth, sun_angle_deg, intended_scene(calibration, moon.image))
    points = fit.points_px[fit.inliers]
    offset = truth.radial_offset(points)
    camera = calibration.camera
    outward = points - truth.centre_px
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    on_truth = points - offset[:, None] * outward
    offset_arcsec = np.sign(offset) * angular_error_arcsec(
        camera_los(on_truth, camera), camera_los(points, camera)
    )
    statistics = {
        "limb_points": int(fit.inliers.sum()),
        "edge_blur_sigma_px": fit.blur_sigma_px,
        "rejected_points": int((~fit.inliers).sum()),
        "mean_offset_px": float(offset.mean()),
        "median_offset_px": float(np.median(offset)),
        "mean_offset_arcsec": float(offset_arcsec.mean()),
        "abs_offset_px": summary(np.abs(offset)),
        "abs_offset_arcsec": summary(np.abs(offset_arcsec)),
        **limb_shift(offset, outward),
    }
    return LimbErrors(points, offset, offset_arcsec, truth, fit.ellipse, statistics)
