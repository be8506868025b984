"""Calibration and compensation speed, each beside the bare OpenCV/numpy call it builds on.

Each measured path also times its baseline in the same test (interleaved, min of N) and records
the ratio in extra_info["ratio_to_baseline"] (see conftest.py): the README's Performance table.
"""

import cv2
import numpy as np
import pytest

from hardware.base import CameraIntrinsics, RadiometricCurve
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.compensation.pixelic import PixelicCompensator, upstream_maps
from retina_gui.core.compensation.subpixel import render_point_sources
from retina_gui.core.imaging.centroids import detect_spots

SCREEN = ScreenCamera(1920, 1200, -5661.0)
CURVE = RadiometricCurve(2.2, 8)
CAMERA = CameraIntrinsics(
    np.array([[7246.4, 0, 1023.5], [0, 7246.4, 767.5], [0, 0, 1]]), np.zeros(5), 2048, 1536
)


@pytest.fixture(scope="module")
def calibration():
    x, y = np.meshgrid(np.linspace(-20, 1940, 50), np.linspace(-20, 1220, 32))
    los = SCREEN.los(np.column_stack([x.ravel(), y.ravel()]))
    theta = np.radians(0.8)
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    warped = 1.03 * (los * (1 + 0.05 * np.sum(los**2, axis=1, keepdims=True))) @ rotation.T
    model, _ = fit_error_model(los, warped, degree=5)
    return Calibration(SCREEN, CAMERA, model)


@pytest.fixture(scope="module")
def scene():
    return np.random.default_rng(0).integers(0, 256, (1200, 1920), dtype=np.uint8)


@pytest.fixture(scope="module")
def spot_frame():
    rng = np.random.default_rng(1)
    x, y = np.meshgrid(np.linspace(40, 2000, 25), np.linspace(40, 1490, 20))
    xy = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (500, 2))
    frame = np.zeros((1536, 2048), np.float32)
    frame[np.rint(xy[:, 1]).astype(int), np.rint(xy[:, 0]).astype(int)] = 30000.0
    frame = cv2.GaussianBlur(frame, (0, 0), 1.8) + rng.normal(64, 3, frame.shape)
    return np.clip(frame, 0, 4095).astype(np.uint16)


@pytest.mark.benchmark(group="upstream remap 1920x1200")
def test_pixelic_compensator_apply(benchmark, ratio_to_baseline, calibration, scene):
    compensator = PixelicCompensator(calibration)
    out = benchmark(compensator.apply, scene)
    assert out.shape == scene.shape and out.dtype == np.uint8

    def bare():
        return cv2.remap(scene, compensator.map_xy, compensator.map_frac, cv2.INTER_LINEAR)

    assert np.array_equal(out, bare())
    ratio_to_baseline(lambda: compensator.apply(scene), bare, "cv2.remap, same maps", rounds=40)


@pytest.mark.benchmark(group="upstream remap 1920x1200")
def test_bare_cv2_remap_same_maps(benchmark, calibration, scene):
    compensator = PixelicCompensator(calibration)
    out = benchmark(cv2.remap, scene, compensator.map_xy, compensator.map_frac, cv2.INTER_LINEAR)
    assert np.array_equal(out, compensator.apply(scene))


@pytest.mark.benchmark(group="upstream remap 1920x1200")
def test_bare_cv2_remap_float_maps(benchmark, calibration, scene):
    map_x, map_y = upstream_maps(calibration)
    out = benchmark(cv2.remap, scene, map_x, map_y, cv2.INTER_LINEAR)
    assert out.shape == scene.shape


def stars(n: int = 10_000):
    rng = np.random.default_rng(2)
    return rng.uniform([2, 2], [1917, 1197], (n, 2)), rng.uniform(0.01, 0.3, n)


def bare_bincount():
    """The one accumulation the split ends in: np.bincount of 30,000 pixels into the frame."""
    targets, flux = stars()
    pixels = np.rint(np.repeat(targets, 3, axis=0)).astype(np.int64)
    flat = pixels[:, 1] * 1920 + pixels[:, 0]
    weights = np.repeat(flux / 3, 3)
    return lambda: np.bincount(flat, weights, 1920 * 1200)


@pytest.mark.benchmark(group="sub-pixel 10,000 stars")
def test_subpixel_render_10000_stars(benchmark, ratio_to_baseline):
    targets, flux = stars()
    frame, drawn = benchmark(render_point_sources, targets, flux, 1920, 1200, CURVE)
    assert drawn.all() and frame.shape == (1200, 1920)
    ratio_to_baseline(
        lambda: render_point_sources(targets, flux, 1920, 1200, CURVE),
        bare_bincount(),
        "np.bincount of 30,000 pixels",
        rounds=60,
    )


@pytest.mark.benchmark(group="sub-pixel 10,000 stars")
def test_bare_bincount_of_30000_pixels(benchmark):
    image = benchmark(bare_bincount())
    assert np.isclose(image.sum(), stars()[1].sum())


def bare_threshold_and_components(frame: np.ndarray, threshold: float):
    """The bare pass: one threshold of the frame and OpenCV's default connected components."""
    return cv2.connectedComponentsWithStats((frame > threshold).view(np.uint8), connectivity=8)


@pytest.fixture(scope="module")
def spot_threshold(spot_frame):
    spots = detect_spots(spot_frame, saturation_dn=4095)
    return spots.background_dn + 6 * spots.noise_dn


@pytest.mark.benchmark(group="centroiding 2048x1536, 500 spots")
def test_detect_spots_500(benchmark, ratio_to_baseline, spot_frame, spot_threshold):
    spots = benchmark(detect_spots, spot_frame, saturation_dn=4095)
    assert len(spots) == 500
    mask = (spot_frame > spot_threshold).view(np.uint8)
    ratio_to_baseline(
        lambda: detect_spots(spot_frame, saturation_dn=4095),
        lambda: bare_threshold_and_components(spot_frame, spot_threshold),
        "threshold + cv2.connectedComponentsWithStats",
        # for the record: the labelling detect_spots uses, alone on the same mask
        others={
            "Grana labelling alone": lambda: cv2.connectedComponentsWithStatsWithAlgorithm(
                mask, 8, cv2.CV_32S, cv2.CCL_GRANA
            )
        },
    )


@pytest.mark.benchmark(group="centroiding 2048x1536, 500 spots")
def test_bare_threshold_and_connected_components_500(benchmark, spot_frame, spot_threshold):
    count, *_ = benchmark(bare_threshold_and_components, spot_frame, spot_threshold)
    assert count == 501
