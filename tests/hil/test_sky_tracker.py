"""The reference star tracker on ideal frames rendered from the truth (real Hipparcos geometry,
two cameras), and frames it must leave unsolved. Its tolerances are its defaults (0.3 px
centroids), not the frames' noise."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sky_frames import hipparcos, ideal_frame

from hardware.base import CameraIntrinsics
from hardware.presets import load_camera_preset
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky.attitudes import random_attitude
from retina_gui.core.hil.sky.field import field_stars
from retina_gui.core.hil.sky.scoring import attitude_summary, frame_score
from retina_gui.core.hil.sky.tracker import StarTracker, wahba

FRAMES = 300
FOCAL_12MM_PX = 12.0 / 0.00345
# a wide 12 mm objective (33 x 25 deg) with strong barrel distortion, beside the two presets
WIDE = CameraIntrinsics(
    np.array([[FOCAL_12MM_PX, 0, 1023.5], [0, FOCAL_12MM_PX, 767.5], [0, 0, 1]]),
    np.array([-0.2, 0.05, 0.0, 0.0, 0.0]),
    2048,
    1536,
)
# camera, magnitude limit, cross-boresight p99 bound on ideal frames (0.05 px centroids)
CAMERAS = [("cam-25mm", 6.5, 1.0), ("cam-50mm", 7.5, 1.0), ("wide-12mm", 5.5, 2.5)]


@pytest.fixture(scope="module", params=CAMERAS, ids=lambda c: c[0])
def setup(request):
    camera, limit, cross_p99 = request.param
    intrinsics = WIDE if camera == "wide-12mm" else load_camera_preset(camera).intrinsics
    catalogue = hipparcos(limit)
    return catalogue, intrinsics, StarTracker(catalogue, intrinsics), cross_p99


def test_ideal_frames_are_solved_to_an_arcsecond(setup):
    catalogue, intrinsics, tracker, cross_p99 = setup
    rng = np.random.default_rng(2024)
    scores, wrong_ids, false_matched, false_total = [], 0, 0, 0
    for k in range(FRAMES):
        truth = random_attitude(99, k)
        frame = ideal_frame(catalogue, truth, intrinsics, rng)
        solution = tracker.solve(frame.centroids_px, frame.brightness)
        scores.append(frame_score(truth, solution.attitude if solution.solved else None))
        if solution.solved:
            real = (frame.true_ids >= 0) & ~frame.double & (solution.matched_ids >= 0)
            wrong_ids += int(np.sum(solution.matched_ids[real] != frame.true_ids[real]))
            false_matched += int(np.sum(solution.matched_ids[frame.true_ids < 0] >= 0))
            false_total += int(np.sum(frame.true_ids < 0))
            assert solution.n_matched == int(np.sum(solution.matched_ids >= 0))
            assert solution.n_matched >= 0.8 * np.sum(frame.true_ids >= 0)
            assert 0 < solution.residual_arcsec < 10
    summary = attitude_summary(scores)
    assert summary["solved_pct"] >= 99.5
    assert summary["ape_over_300_pct"] == 0
    assert summary["cross_boresight_arcsec"]["p99"] <= cross_p99
    assert summary["about_boresight_arcsec"]["p99"] <= 15.0
    assert wrong_ids == 0
    assert false_matched <= 0.01 * false_total


def test_noisier_centroids_still_solve(setup):
    """Centroids at the paper's 0.3 px: solved, the errors grow with the noise."""
    catalogue, intrinsics, tracker, _ = setup
    rng = np.random.default_rng(5)
    scores = []
    for k in range(60):
        truth = random_attitude(5, k)
        frame = ideal_frame(catalogue, truth, intrinsics, rng, sigma_px=0.3, false_stars=5)
        solution = tracker.solve(frame.centroids_px, frame.brightness)
        scores.append(frame_score(truth, solution.attitude))
    summary = attitude_summary(scores)
    assert summary["solved_pct"] >= 98
    assert summary["cross_boresight_arcsec"]["max"] < 15


def test_random_points_are_not_solved(setup):
    catalogue, intrinsics, tracker, _ = setup
    rng = np.random.default_rng(1)
    for n in (6, 30, 80):
        for _ in range(5):
            points = rng.uniform([0, 0], [intrinsics.width, intrinsics.height], (n, 2))
            solution = tracker.solve(points, rng.random(n))
            assert not solution.solved and solution.attitude is None
            assert solution.matched_ids.tolist() == [-1] * n and solution.n_matched == 0


def test_too_few_stars_are_not_solved(setup):
    catalogue, intrinsics, tracker, _ = setup
    truth = random_attitude(99, 0)
    stars = field_stars(catalogue, truth, intrinsics)
    for n in (0, 3, 4):
        solution = tracker.solve(stars.xy_px[:n])
        assert not solution.solved and len(solution.matched_ids) == n
    assert tracker.solve(stars.xy_px[:12]).solved  # enough of the same stars


def test_brightness_orders_the_centroids_and_ids_follow_them(setup):
    catalogue, intrinsics, tracker, _ = setup
    truth = random_attitude(99, 7)
    stars = field_stars(catalogue, truth, intrinsics)
    reverse = slice(None, None, -1)
    solution = tracker.solve(stars.xy_px[reverse], 10 ** (-0.4 * stars.magnitudes[reverse]))
    single = ~stars.double[reverse]
    assert solution.solved
    assert np.array_equal(solution.matched_ids[single], stars.ids[reverse][single])


def test_centroid_noise_weighs_the_solution():
    """Faint stars' centroids are noisier: weighted by each one's noise (the frame's floor
    estimated from the residuals), the roll is found better than with every star alike."""
    intrinsics = load_camera_preset("cam-25mm").intrinsics
    catalogue = hipparcos(6.5)
    tracker = StarTracker(catalogue, intrinsics)
    rng = np.random.default_rng(11)
    alike, weighted = [], []
    for k in range(80):
        truth = random_attitude(11, k)
        stars = field_stars(catalogue, truth, intrinsics, double_separation_px=2.0)
        noise = 0.02 * 10 ** (0.3 * (stars.magnitudes - 3.0))  # 0.02 px at magnitude 3
        total = np.hypot(noise, 0.03)  # and a floor the noise does not say
        xy = stars.xy_px + rng.normal(0.0, 1.0, stars.xy_px.shape) * total[:, None]
        brightness = 10 ** (-0.4 * stars.magnitudes)
        for sigma, scores in ((None, alike), (noise, weighted)):
            solution = tracker.solve(xy, brightness, sigma)
            scores.append(frame_score(truth, solution.attitude).about_boresight_arcsec)
    rms_alike, rms_weighted = (np.sqrt(np.nanmean(np.square(s))) for s in (alike, weighted))
    assert np.isfinite(weighted).all()
    assert rms_weighted < 0.85 * rms_alike, (rms_weighted, rms_alike)


def test_wahba_recovers_a_rotation_and_batches():
    rng = np.random.default_rng(0)
    truth = Rotation.random(4, random_state=1)
    v = rng.normal(size=(4, 6, 3))
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    camera = np.einsum("mij,mnj->mni", truth.as_matrix(), v)
    assert np.allclose(wahba(camera, v), truth.as_matrix())
    assert np.allclose(wahba(camera[0], v[0]), truth[0].as_matrix())


def test_tracker_arguments_are_checked():
    intrinsics = load_camera_preset("cam-25mm").intrinsics
    with pytest.raises(RetinaError, match="fewer than 3 stars"):
        StarTracker(hipparcos(-1.0), intrinsics)
    with pytest.raises(RetinaError, match="min_matches"):
        StarTracker(hipparcos(6.5), intrinsics, min_matches=3)
    tracker = StarTracker(hipparcos(6.5), intrinsics)
    with pytest.raises(RetinaError, match="5 brightnesses for 6 centroids"):
        tracker.solve(np.ones((6, 2)), np.ones(5))
    with pytest.raises(RetinaError, match="centroids must be an"):
        tracker.solve(np.ones((6, 3)))
    with pytest.raises(RetinaError, match="4 centroid sigmas for 6 centroids"):
        tracker.solve(np.ones((6, 2)), sigma_px=np.ones(4))
