"""The twin's unmodelled error sources, measured through its frames at their intended sizes.

Panel emission non-uniformity, the true display curve's deviation from the nominal one, the
frame-to-frame LoS jitter (common and per spot) and the mid-spatial-frequency distortion that a
degree-5 polynomial cannot follow (hardware.sim docstring). They are measured on the paraxial
twin (`sim-paraxial`), whose thin lenses add no field-dependent blur, vignetting or high-order
distortion of their own to what is measured; the traced twin draws the same sources.
"""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth
from hardware.sim.facility import ErrorScales
from hardware.sim.render import render_dense

from .conftest import lit_frame, weighted_centroids
from .test_sim_geometry import _poly_design

PROFILE = "sim-paraxial"


@pytest.fixture(scope="module")
def sim_bench():
    bench = load_bench(PROFILE, seed=1)
    yield bench
    bench.close()


def _dot_grid(bench, step_px):
    """Screen pixels on a grid, and their true camera positions, kept well inside the frame."""
    xs, ys = np.meshgrid(np.arange(60, 1900, step_px), np.arange(50, 1180, step_px))
    dots = np.column_stack([xs.ravel(), ys.ravel()])
    where = truth.screen_to_camera(bench, dots.astype(float))
    inside = np.all((where > 20) & (where < [2048 - 21, 1536 - 21]), axis=1)
    return dots[inside], where[inside]


def _fluxes(bench, where, half=14):
    data = bench.camera.grab().data.astype(np.float64) - bench.camera.preset.noise.dark_level_dn
    x, y = np.rint(where).astype(int).T
    return np.array([data[r - half : r + half + 1, c - half : c + half + 1].sum()
                     for c, r in zip(x, y, strict=True)])  # fmt: skip


SCALES = ErrorScales()  # the intended sizes


def _jitter_px(bench, arcsec):
    return arcsec / bench.camera.preset.ifov_arcsec


def test_panel_emission_varies_by_three_percent_rms_from_pixel_to_pixel(sim_bench):
    dots, where = _dot_grid(sim_bench, 60)
    sim_bench.show(lit_frame(sim_bench, dots))
    flux = np.mean([_fluxes(sim_bench, where) for _ in range(2)], axis=0)
    relative = flux / flux.mean()
    assert len(dots) > 400
    # 3 %; photon noise adds ~0.3 % in quadrature
    assert relative.std() == pytest.approx(SCALES.emission_rms, rel=0.15)
    # and it is the panel's fixed pattern: the same pixels are bright in every frame
    assert np.corrcoef(relative, truth.emission(sim_bench, dots.astype(float)))[0, 1] > 0.95


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_true_display_curve_is_a_few_percent_off_the_nominal_one(seed):
    bench = load_bench(PROFILE, seed=seed)
    dots, where = _dot_grid(bench, 90)
    bench.camera.set_exposure(4000.0)
    bench.show(lit_frame(bench, dots, 255))
    full = _fluxes(bench, where)
    bench.camera.set_exposure(16000.0)
    bench.show(lit_frame(bench, dots, 128))
    half = _fluxes(bench, where) / 4.0
    # the ratio per pixel cancels the pixel's own emission: what is left is the panel's curve
    deviation = np.median(half / full) / bench.display.radiometry.radiance(128) - 1.0
    assert 0.01 < abs(deviation) < 0.04


def test_frames_jitter_by_a_common_shift_and_a_tiny_shift_per_spot():
    bench = load_bench(PROFILE, seed=3)
    dots, where = _dot_grid(bench, 90)
    bench.show(lit_frame(bench, dots))
    dark = bench.camera.preset.noise.dark_level_dn

    def offsets(frames):
        measured = np.array([weighted_centroids(bench.camera.grab().data, where, dark)
                             for _ in range(frames)])  # fmt: skip
        common = (measured - where).mean(axis=1)  # (frames, 2)
        own = measured - where - common[:, None, :]
        return common, (own.std(axis=0, ddof=1) ** 2).mean()

    common, own_var = offsets(24)
    twin = bench.camera._twin
    twin._spot_jitter_px = 0.0  # the same spots without their own jitter: centroid noise only
    _, noise_var = offsets(24)
    jitter_px = _jitter_px(bench, SCALES.jitter_arcsec)
    spot_px = _jitter_px(bench, SCALES.spot_jitter_arcsec)
    print(f"common {common.std(axis=0)} px, own {np.sqrt(own_var - noise_var):.4f} px")
    assert len(dots) > 150
    assert common.std(ddof=1) == pytest.approx(jitter_px, rel=0.3)  # ~0.02 px per axis
    assert np.abs(common.mean(axis=0)).max() < jitter_px  # about the truth, not biased
    assert np.sqrt(own_var - noise_var) == pytest.approx(spot_px, rel=0.35)


def test_dense_frames_carry_the_jitter_too():
    bench = load_bench(PROFILE, seed=3)
    bench.camera._twin.sparse_limit = 0  # the dense path even for a few lit pixels
    dots, where = _dot_grid(bench, 200)
    bench.show(lit_frame(bench, dots))
    dark = bench.camera.preset.noise.dark_level_dn
    common = np.array([(weighted_centroids(bench.camera.grab().data, where, dark) - where)
                       .mean(axis=0) for _ in range(16)])  # fmt: skip
    assert common.std(ddof=1) == pytest.approx(_jitter_px(bench, SCALES.jitter_arcsec), rel=0.4)


def test_dense_shift_moves_the_image_by_exactly_that_much(sim_bench):
    sim_bench.show(lit_frame(sim_bench, [[960, 600]]))
    twin = sim_bench.camera._twin
    maps = twin._dense_maps(twin.model())
    # a smooth blob: the bilinear resampling of sharp pixel edges would bias the centroid
    screen_rows, screen_cols = np.mgrid[:1200, :1920]
    radiance = np.exp(-((screen_cols - 960.0) ** 2 + (screen_rows - 600.0) ** 2) / 128.0)
    radiance = radiance.astype(np.float32)
    rows, cols = np.mgrid[:1536, :2048]

    def centroid(image):
        return np.array([(image * cols).sum(), (image * rows).sum()]) / image.sum()

    still = centroid(render_dense(radiance, maps))
    moved = centroid(render_dense(radiance, maps, (0.3, -0.2)))
    # the maps move by their mean slope: the local plate scale differs by a few %
    np.testing.assert_allclose(moved - still, [0.3, -0.2], atol=0.003)


@pytest.mark.parametrize("seed", [2, 5])
def test_mid_frequency_distortion_is_left_by_a_degree_5_fit(seed):
    """A few hundredths of a camera pixel that the calibration's polynomial cannot follow; the
    truth map holds it (graders see the real map)."""
    bench = load_bench(PROFILE, seed=seed)
    dots, where = _dot_grid(bench, 40)
    bench.show(lit_frame(bench, dots))
    dark = bench.camera.preset.noise.dark_level_dn
    # the common jitter of each frame is a constant term: the fit takes it out
    measured = np.mean([weighted_centroids(bench.camera.grab().data, where, dark)
                        for _ in range(3)], axis=0)  # fmt: skip
    design = _poly_design((dots - [959.5, 599.5]) / [959.5, 599.5], 5)

    def residual(points):
        coeffs, *_ = np.linalg.lstsq(design, points, rcond=None)
        return points - design @ coeffs

    seen, true = residual(measured), residual(where)
    rms_px = np.sqrt((seen**2).sum(axis=1).mean())
    print(f"seed {seed}: degree-5 residual rms {rms_px:.4f} px, max {np.abs(seen).max():.4f}")
    assert len(dots) > 1000
    assert 0.012 < rms_px < 0.035
    assert 0.03 < np.hypot(*true.T).max() < 0.07  # the ripple's amplitude
    assert np.corrcoef(seen.ravel(), true.ravel())[0, 1] > 0.9
