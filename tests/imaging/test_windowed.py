"""Windowed centroids: exact on noiseless symmetric spots, less noisy than the box centroid on
faint ones, and the frame's PSF width measured from its bright spots."""

import numpy as np
import pytest
from scipy.special import erf

from retina_gui.core.imaging.centroids import detect_spots
from retina_gui.core.imaging.windowed import psf_sigma_px, windowed_centroids

SHAPE = (400, 600)
BACKGROUND = 64.0


def gaussian_frame(xy, flux, sigma, noise=0.0, seed=0):
    """Pixel-integrated Gaussian spots on a flat background, with Gaussian read noise."""
    image = np.zeros((SHAPE[0] + 40, SHAPE[1] + 40))  # 20 px of margin around the frame
    reach = int(np.ceil(6 * sigma))
    for (x, y), f in zip(xy, flux, strict=True):
        cx, cy = int(round(x)), int(round(y))
        xs = np.arange(cx - reach, cx + reach + 2) - 0.5
        ys = np.arange(cy - reach, cy + reach + 2) - 0.5
        px = np.diff(erf((xs - x) / (np.sqrt(2) * sigma))) / 2
        py = np.diff(erf((ys - y) / (np.sqrt(2) * sigma))) / 2
        image[cy - reach + 20 : cy + reach + 21, cx - reach + 20 : cx + reach + 21] += f * np.outer(
            py, px
        )
    image = image[20:-20, 20:-20] + BACKGROUND
    image += np.random.default_rng(seed).normal(0, noise, SHAPE) if noise else 0
    return np.clip(np.rint(image), 0, 4095).astype(np.uint16)


def grid(n_x=8, n_y=5, seed=1):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(50, 550, n_x), np.linspace(50, 350, n_y))
    return np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (n_x * n_y, 2))


def test_noiseless_spots_are_found_where_they_are():
    xy = grid()
    image = gaussian_frame(xy, np.full(len(xy), 4e4), sigma=2.0)
    spots = detect_spots(image)
    refined = windowed_centroids(image, spots).spots
    order = np.argsort(refined.xy_px[:, 1] * 1e4 + refined.xy_px[:, 0])
    found = refined.xy_px[order][np.argsort(np.argsort(xy[:, 1] * 1e4 + xy[:, 0]))]
    assert len(refined) == len(xy)
    assert np.abs(found - xy).max() < 0.01  # rounding the frame to DN is all that is left
    assert np.array_equal(refined.flux_dn, spots.flux_dn)  # only the positions change


@pytest.mark.parametrize("sigma", [1.2, 2.2])
def test_the_psf_width_is_measured_on_the_frame(sigma):
    xy = grid()
    image = gaussian_frame(xy, np.full(len(xy), 3e4), sigma=sigma, noise=1.5)
    residual = image.astype(np.float32) - BACKGROUND
    assert psf_sigma_px(residual, detect_spots(image)) == pytest.approx(sigma, rel=0.04)


def test_faint_spots_are_less_noisy_than_their_box_centroids_and_say_how_noisy():
    xy = grid(10, 6)
    flux = np.full(len(xy), 700.0)  # SNR ~ 20 over a PSF of sigma 2.2 px, noise 1.5 DN
    flux[:6] = 3e4  # a few bright stars give the PSF's width
    box, windowed, predicted = [], [], []
    for seed in range(6):
        image = gaussian_frame(xy, flux, sigma=2.2, noise=1.5, seed=seed)
        spots = detect_spots(image)
        found = windowed_centroids(image, spots)
        assert found.psf_sigma_px == pytest.approx(2.2, rel=0.05)
        for positions, errors in ((spots.xy_px, box), (found.spots.xy_px, windowed)):
            distance = np.linalg.norm(positions[:, None] - xy[6:][None], axis=2)
            nearest = np.argmin(distance, axis=0)
            close = distance[nearest, np.arange(len(nearest))] < 2
            errors.append((positions[nearest[close]] - xy[6:][close]).ravel())
            if errors is windowed:
                predicted.append(found.sigma_px[nearest[close]])
    box_rms, windowed_rms = (np.sqrt(np.mean(np.concatenate(e) ** 2)) for e in (box, windowed))
    assert len(np.concatenate(windowed)) >= 0.9 * 2 * 6 * (len(xy) - 6)
    assert windowed_rms < 0.6 * box_rms, (windowed_rms, box_rms)
    # the noise each position carries, per axis, is the scatter they show
    assert np.sqrt(np.mean(np.concatenate(predicted) ** 2)) == pytest.approx(windowed_rms, rel=0.15)


def test_a_spot_whose_window_leaves_the_frame_keeps_its_centroid():
    xy = np.array([[4.2, 200.3], [300.4, 200.6], [320.1, 120.2], [250.7, 300.4]])
    image = gaussian_frame(xy, np.full(len(xy), 3e4), sigma=2.0)
    spots = detect_spots(image, window_radius_px=3)
    refined = windowed_centroids(image, spots).spots
    edge = refined.xy_px[:, 0] < 20
    assert np.array_equal(refined.xy_px[edge], spots.xy_px[edge])
    assert np.abs(refined.xy_px[~edge] - spots.xy_px[~edge]).max() < 0.2
