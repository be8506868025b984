import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.centroids import detect_spots

from .synthetic import render_spots

SHAPE = (400, 600)


def spot_grid(step: float = 40.0, jitter_seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(jitter_seed)
    x, y = np.meshgrid(np.arange(40, 560, step), np.arange(40, 360, step))
    return np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (x.size, 2))


def match(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Error of the found spot nearest to each true spot."""
    distance = np.linalg.norm(found[None, :, :] - truth[:, None, :], axis=2)
    return found[distance.argmin(axis=1)] - truth


def test_centroids_are_sub_pixel_accurate_and_unbiased():
    truth = spot_grid()
    frame = render_spots(truth, 20000.0, SHAPE, sigma_px=1.8, read_noise=3.0)
    spots = detect_spots(frame)
    assert len(spots) == len(truth)
    error = match(spots.xy_px, truth)
    assert np.sqrt(np.mean(error**2)) < 0.02
    assert np.all(np.abs(error.mean(axis=0)) < 0.005)
    assert np.allclose(spots.flux_dn, 20000.0, rtol=0.02)
    assert np.all(spots.snr > 50)
    assert abs(spots.background_dn - 100) < 1 and 2.5 < spots.noise_dn < 3.5


def test_faint_spots_have_lower_snr_and_larger_error():
    truth = spot_grid()
    bright = detect_spots(render_spots(truth, 20000.0, SHAPE, seed=1))
    faint = detect_spots(render_spots(truth, 1500.0, SHAPE, seed=1))
    assert np.median(faint.snr) < np.median(bright.snr) / 5
    faint_rms = np.sqrt(np.mean(match(faint.xy_px, truth) ** 2))
    bright_rms = np.sqrt(np.mean(match(bright.xy_px, truth) ** 2))
    assert faint_rms > bright_rms


def test_saturated_spots_are_rejected():
    truth = spot_grid()
    flux = np.full(len(truth), 20000.0)
    flux[:5] = 400000.0
    frame = render_spots(truth, flux, SHAPE, saturation=4095)
    spots = detect_spots(frame, saturation_dn=4095)
    saturated = spots.rejected_xy_px[spots.rejected_reason == "saturated"]
    assert len(saturated) == 5
    assert np.max(np.abs(match(saturated, truth[:5]))) < 1
    assert len(spots) == len(truth) - 5


def test_merged_pairs_and_edge_clipped_spots_are_rejected():
    truth = spot_grid()
    pair = np.array([[300.0, 200.0], [303.0, 200.5]])
    edge = np.array([[1.0, 150.0], [598.5, 100.0]])
    field = np.vstack([truth[np.linalg.norm(truth - [300, 200], axis=1) > 20], pair, edge])
    spots = detect_spots(render_spots(field, 20000.0, SHAPE))
    reasons = dict(zip(*np.unique(spots.rejected_reason, return_counts=True), strict=True))
    assert reasons.get("merged") == 1
    assert reasons.get("edge") == 2
    assert np.min(np.linalg.norm(spots.xy_px - [301.5, 200.25], axis=1)) > 10


def test_empty_frame_gives_no_spots():
    spots = detect_spots(render_spots(np.zeros((0, 2)), 1.0, SHAPE))
    assert len(spots) == 0


def test_refuses_colour_frames():
    with pytest.raises(RetinaError, match="2-D grey frame"):
        detect_spots(np.zeros((10, 10, 3)))
