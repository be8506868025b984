"""The twin's camera: radiometry, noise statistics, saturation and reproducibility."""

import numpy as np
import pytest

from hardware.profile import load_bench
from hardware.sim import truth

from .conftest import lit_frame

PATCH = (slice(700, 828), slice(960, 1088))  # 128 x 128 camera pixels near the centre


def _flat(bench, dn, exposure_us, gain_db=0.0):
    bench.show(np.full((1200, 1920), dn, np.uint8))
    bench.camera.set_exposure(exposure_us)
    bench.camera.set_gain(gain_db)
    return [bench.camera.grab().data[PATCH].astype(np.float64) for _ in range(2)]


@pytest.mark.parametrize("gain_db", [0.0, 6.0])
def test_flat_frame_noise_matches_shot_plus_read_model(sim_bench, gain_db):
    noise = sim_bench.camera.preset.noise
    a, b = _flat(sim_bench, 200, 400.0, gain_db)
    g = noise.conversion_gain_dn_per_e * 10 ** (gain_db / 20)
    electrons = (np.mean([a.mean(), b.mean()]) - noise.dark_level_dn) / g
    assert 1000 < electrons < noise.full_well_e / 2
    measured = np.var(a - b) / 2  # the difference removes the fixed illumination pattern
    expected = g**2 * (electrons + noise.read_noise_e**2) + 1 / 12  # shot + read + ADC
    assert measured == pytest.approx(expected, rel=0.05)


def test_dark_frame_is_dark_level_plus_read_noise(sim_bench):
    noise = sim_bench.camera.preset.noise
    frame = sim_bench.camera.grab().data.astype(np.float64)  # nothing shown: no backlight leakage
    assert frame.mean() == pytest.approx(noise.dark_level_dn, abs=0.01)
    read_dn = noise.conversion_gain_dn_per_e * noise.read_noise_e
    assert frame.std() == pytest.approx(np.hypot(read_dn, np.sqrt(1 / 12)), rel=0.03)


def test_lit_pixel_flux_is_radiance_times_exposure_times_gain(sim_bench):
    noise = sim_bench.camera.preset.noise
    point = np.array([[960, 600]])
    where = np.rint(truth.screen_to_camera(sim_bench, point.astype(float))[0]).astype(int)
    window = (slice(where[1] - 20, where[1] + 21), slice(where[0] - 20, where[0] + 21))

    def flux_dn(dn, exposure_us, gain_db):
        sim_bench.show(lit_frame(sim_bench, point, dn))
        sim_bench.camera.set_exposure(exposure_us)
        sim_bench.camera.set_gain(gain_db)
        data = sim_bench.camera.grab().data[window].astype(np.float64)
        return (data - noise.dark_level_dn).sum()

    # exposures that keep the sharpest spot (sigma ~1 px in focus) below full scale
    full = flux_dn(255, 2000.0, 0.0)
    peak_rate = 14.0  # e-/us of a nominal full-DN pixel (sim.toml), times this pixel's emission
    peak_rate *= truth.emission(sim_bench, point.astype(float))[0]
    assert full == pytest.approx(noise.conversion_gain_dn_per_e * peak_rate * 2000.0, rel=0.02)
    assert flux_dn(255, 4000.0, 0.0) / full == pytest.approx(2.0, rel=0.02)
    assert flux_dn(255, 2000.0, 20 * np.log10(2)) / full == pytest.approx(2.0, rel=0.02)
    # the true panel curve is gamma-like, near the nominal 2.2 the profile states
    half = flux_dn(128, 16000.0, 0.0) / (8 * full)
    nominal = sim_bench.display.radiometry.radiance(128)
    assert half == pytest.approx(nominal, rel=0.05)
    assert half != pytest.approx(nominal, rel=1e-3)  # but not exactly (a hidden residual)


def test_saturation_clips_at_full_well(sim_bench):
    noise = sim_bench.camera.preset.noise
    a, _ = _flat(sim_bench, 255, 200000.0)
    full_well_dn = round(noise.dark_level_dn + noise.full_well_e * noise.conversion_gain_dn_per_e)
    assert a.max() == full_well_dn
    a, _ = _flat(sim_bench, 255, 200000.0, gain_db=12.0)
    assert a.max() == 4095  # the ADC clips first at high gain


def test_same_seed_same_frames_different_seed_different():
    frames = []
    for seed in (11, 11, 12):
        bench = load_bench("sim", seed=seed)
        bench.show(lit_frame(bench, [[960, 600], [500, 300], [1400, 900]]))
        frames.append(bench.camera.grab().data)
    assert np.array_equal(frames[0], frames[1])
    assert not np.array_equal(frames[0], frames[2])
    e11, e12 = (truth.hidden_errors(load_bench("sim", seed=s)) for s in (11, 12))
    assert e11 == truth.hidden_errors(load_bench("sim", seed=11))
    assert e11["screen_rotation_deg"] != e12["screen_rotation_deg"]


def test_successive_frames_have_independent_noise(sim_bench):
    a = sim_bench.camera.grab().data.astype(np.float64)
    b = sim_bench.camera.grab().data.astype(np.float64)
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.01


def test_dense_and_sparse_paths_agree_on_flux():
    bench = load_bench("sim", seed=2)
    bench.camera.set_exposure(1000.0)
    dark = bench.camera.preset.noise.dark_level_dn
    block = np.zeros((1200, 1920), np.uint8)
    block[560:640, 900:1020] = 255  # 9600 lit pixels: sparse path
    bench.show(block)
    sparse = bench.camera.grab().data.astype(np.float64) - dark
    bench.camera._twin.sparse_limit = 0  # force the dense path on the same frame
    dense = bench.camera.grab().data.astype(np.float64) - dark
    assert dense.sum() == pytest.approx(sparse.sum(), rel=0.01)
    rows, cols = np.nonzero(sparse > sparse.max() / 2)
    rows_d, cols_d = np.nonzero(dense > dense.max() / 2)
    assert abs(rows.mean() - rows_d.mean()) < 0.2 and abs(cols.mean() - cols_d.mean()) < 0.2


def test_vignetting_dims_the_field_edge_when_the_camera_leaves_its_pupil_position(sim_bench):
    """Section 4.2: off its optimal s_cam the camera pupil is no longer filled at the field edge."""
    # the screen pixels 40 camera px inside a sensor corner, and at the sensor's centre
    corner = truth.camera_to_screen(sim_bench, np.array([[2007.0, 40.0], [1023.5, 767.5]]))
    points = np.rint(corner).astype(int)
    dark = sim_bench.camera.preset.noise.dark_level_dn
    sim_bench.camera.set_exposure(4000.0)
    # the mounting errors already clip the corner a little; the centre's beam is whole
    nominal = truth.transmission(sim_bench, points.astype(float))
    assert nominal[1] == 1.0

    def fluxes():
        sim_bench.show(lit_frame(sim_bench, points))
        where = np.rint(truth.screen_to_camera(sim_bench, points.astype(float))).astype(int)
        data = sum(sim_bench.camera.grab().data.astype(np.float64) - dark for _ in range(2))
        return np.array([data[y - 18 : y + 19, x - 18 : x + 19].sum() for x, y in where])

    before = fluxes()
    sim_bench.stages["camera"].move_by(25.0)
    sim_bench.stages["camera"].wait()
    passed = truth.transmission(sim_bench, points.astype(float))
    assert passed[0] < nominal[0] - 0.05 and passed[1] == 1.0
    ratio = fluxes() / before
    assert ratio == pytest.approx(passed / nominal, rel=0.02)
