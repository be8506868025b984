"""detect_spots against a plain reference written here: np.median per cell, the whole residual
frame, OpenCV's default labelling, and one Python loop over the spots cutting each window with a
slice and summing in float64. Centroids agree to 1e-6 px, flux and SNR to 1e-6 relative, and
the areas, peaks, rejection reasons, background and noise exactly."""

import threading

import cv2
import numpy as np
import pytest

from retina_gui.core.imaging.centroids import (
    BRACKET_MIN_VALUES,
    MAD_TO_SIGMA,
    detect_spots,
    fast_median,
)

from .synthetic import render_spots

SHAPE = (400, 600)


def reference_detect_spots(
    image,
    k_sigma=6.0,
    min_area_px=3,
    saturation_dn=None,
    window_radius_px=None,
    max_elongation=1.3,
    max_area_factor=3.0,
    cell_px=64,
):
    """(accepted rows, rejected rows, background_dn, noise_dn); a row is a dict of one spot."""
    image = np.asarray(image)
    height, width = image.shape
    ny, nx = max(height // cell_px, 1), max(width // cell_px, 1)
    ch, cw = height // ny, width // nx
    medians = np.empty((ny, nx), np.float32)
    for i in range(ny):
        for j in range(nx):
            medians[i, j] = np.median(image[i * ch : (i + 1) * ch : 2, j * cw : (j + 1) * cw : 2])
    background = cv2.resize(medians, (width, height), interpolation=cv2.INTER_LINEAR)
    residual = image.astype(np.float32) - background
    sample = residual[::3, ::3].ravel()
    sigma = max(float(MAD_TO_SIGMA * np.median(np.abs(sample - np.median(sample)))), 1e-6)
    mask = (residual > k_sigma * sigma).astype(np.uint8)
    _, _, stats, seeds = cv2.connectedComponentsWithStats(mask, connectivity=8)
    stats, seeds = stats[1:], seeds[1:]
    area = stats[:, cv2.CC_STAT_AREA]
    extent = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    big = area >= min_area_px
    if window_radius_px is None:
        typical = np.percentile(extent[big], 90) if big.any() else 3
        window_radius_px = int(np.ceil(typical / 2)) + 2
    r = int(window_radius_px)
    # each component's typical area: the median of the big ones in its cell of a 6 x 6 split
    # of the frame (the frame's median for a cell with none)
    frame_median = np.median(area[big]) if big.any() else np.inf
    cells = [(min(int(y * 6 // height), 5), min(int(x * 6 // width), 5)) for x, y in seeds.tolist()]
    members = {}
    for size, where, counted in zip(area.tolist(), cells, big.tolist(), strict=True):
        if counted:
            members.setdefault(where, []).append(size)
    cell_median = {c: np.median(m) for c, m in members.items()}
    typical = [cell_median.get(where, frame_median) for where in cells]

    def typical_area(label):
        return typical[label]

    offsets = np.arange(-r, r + 1, dtype=np.float64)

    def inside(c):
        return r <= c[0] < width - r and r <= c[1] < height - r

    accepted, rejected = [], []
    for label in range(len(area)):
        xy = seeds[label].astype(np.float64)
        centre = np.rint(xy).astype(int)
        reason, flux, elongation = "", 0.0, 1.0
        if area[label] < min_area_px:
            reason = "small"
        elif area[label] > max_area_factor * typical_area(label):
            reason = "merged"
        elif not inside(centre):
            reason = "edge"
        for final in (False, True):
            if reason:
                break
            patch = residual[centre[1] - r : centre[1] + r + 1, centre[0] - r : centre[0] + r + 1]
            patch = patch.astype(np.float64)
            flux = patch.sum()
            safe = flux if flux > 0 else 1.0
            d = np.array([(patch.sum(axis=0) * offsets).sum(), (patch.sum(axis=1) * offsets).sum()])
            d /= safe
            if final:
                positive = np.clip(patch, 0, None)
                total = max(positive.sum(), 1e-12)
                ox, oy = offsets[None, :] - d[0], offsets[:, None] - d[1]
                mxx = (positive * ox**2).sum() / total
                myy = (positive * oy**2).sum() / total
                mxy = (positive * ox * oy).sum() / total
                half, det = (mxx + myy) / 2, mxx * myy - mxy**2
                root = np.sqrt(max(half**2 - det, 0))
                elongation = np.sqrt((half + root) / max(half - root, 1e-12))
            xy = centre + d
            if not inside(np.rint(xy).astype(int)):
                reason = "edge"
            else:
                centre = np.rint(xy).astype(int)
        if not reason and flux <= 0:  # no flux: small, however elongated
            reason = "small"
        if not reason and elongation > max_elongation:
            reason = "merged"
        peak = 0.0
        if not reason:
            window = image[centre[1] - r : centre[1] + r + 1, centre[0] - r : centre[0] + r + 1]
            peak = float(np.float32(window.max()))
            if saturation_dn is not None and peak >= saturation_dn:
                reason = "saturated"
        row = {"xy": xy, "reason": reason, "flux": flux, "peak": peak, "area": int(area[label])}
        row["snr"] = flux / (sigma * (2 * r + 1))
        (rejected if reason else accepted).append(row)
    return accepted, rejected, float(np.median(background)), sigma


def by_position(xy):
    return np.lexsort((xy[:, 1], xy[:, 0])) if len(xy) else np.zeros(0, int)


def assert_same_spots(image, **kwargs):
    spots = detect_spots(image, **kwargs)
    accepted, rejected, background_dn, noise_dn = reference_detect_spots(image, **kwargs)
    assert spots.background_dn == background_dn and spots.noise_dn == noise_dn
    # the labelling algorithms may number the components differently: compare by position
    want = np.array([row["xy"] for row in accepted]).reshape(-1, 2)
    got, ref = by_position(spots.xy_px), by_position(want)
    assert len(spots) == len(accepted)
    np.testing.assert_allclose(spots.xy_px[got], want[ref], rtol=0, atol=1e-6)
    for field, key in (("flux_dn", "flux"), ("snr", "snr")):
        values = np.array([row[key] for row in accepted])[ref]
        np.testing.assert_allclose(getattr(spots, field)[got], values, rtol=1e-6, atol=1e-9)
    assert np.array_equal(spots.peak_dn[got], np.array([row["peak"] for row in accepted])[ref])
    assert np.array_equal(spots.area_px[got], np.array([row["area"] for row in accepted])[ref])
    want = np.array([row["xy"] for row in rejected]).reshape(-1, 2)
    got, ref = by_position(spots.rejected_xy_px), by_position(want)
    np.testing.assert_allclose(spots.rejected_xy_px[got], want[ref], rtol=0, atol=1e-6)
    reasons = np.array([row["reason"] for row in rejected], dtype=str)
    assert spots.rejected_reason[got].tolist() == reasons[ref].tolist()
    return spots


def grid(step=40.0, seed=0):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(40, 560, step), np.arange(40, 360, step))
    return np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (x.size, 2))


def random_field(seed=7, n=300):
    """Spots anywhere, edges and near neighbours included, fluxes over two decades."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-3, -3], [SHAPE[1] + 3, SHAPE[0] + 3], (n, 2))
    return render_spots(xy, rng.uniform(300, 60000, n), SHAPE, saturation=4095, seed=seed)


FRAMES = {
    "bright grid": lambda: render_spots(grid(), 20000.0, SHAPE, sigma_px=1.8),
    "faint grid": lambda: render_spots(grid(), 1500.0, SHAPE, seed=1),
    "merged and edge": lambda: render_spots(
        np.vstack([grid()[5:], [[300.0, 200.0], [303.0, 200.5], [1.0, 150.0], [598.5, 100.0]]]),
        20000.0,
        SHAPE,
    ),
    "random field": random_field,
    "random field, uint16": lambda: np.clip(np.rint(random_field(8)), 0, 4095).astype(np.uint16),
    "random field, uint8": lambda: np.clip(np.rint(random_field(9) / 16), 0, 255).astype(np.uint8),
    "sloped background": lambda: (
        render_spots(grid(seed=3), 8000.0, SHAPE, seed=3)
        + np.linspace(0, 400, SHAPE[1])[None, :]
        + np.linspace(0, 150, SHAPE[0])[:, None]
    ),
    "odd size": lambda: render_spots(grid(seed=4), 9000.0, SHAPE, seed=4)[:397, :589],
}


@pytest.mark.parametrize("name", FRAMES)
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"saturation_dn": 4095}, {"window_radius_px": 5}, {"k_sigma": 4.0, "min_area_px": 1}],
    ids=["default", "saturation", "radius 5", "k 4"],
)
def test_detect_spots_equals_the_per_spot_reference(name, kwargs):
    assert_same_spots(FRAMES[name](), **kwargs)


def test_a_sim_bench_frame_equals_the_reference():
    from hardware.profile import load_bench
    from retina_gui.core.calibration.patterns import pattern_frame

    bench = load_bench("sim", seed=1)
    try:
        rng = np.random.default_rng(1)
        w, h = bench.display.width, bench.display.height
        dots = np.column_stack([rng.integers(10, w - 10, 600), rng.integers(10, h - 10, 600)])
        bench.show(pattern_frame(dots, w, h, 255))
        bench.camera.set_exposure(2000.0)
        frame = bench.camera.grab().data
    finally:
        bench.close()
    spots = assert_same_spots(frame, saturation_dn=4095)
    assert len(spots) > 300


def test_a_frame_lit_past_16_bit_labels_equals_the_reference():
    """Over 65,535 lit pixels the components are labelled in 32 bits (fewer take 16)."""
    rng = np.random.default_rng(11)
    x, y = np.meshgrid(np.arange(30, 800, 40.0), np.arange(30, 600, 40.0))
    xy = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.5, 0.5, (x.size, 2))
    frame = render_spots(xy, 200000.0, (600, 800), sigma_px=4.0, seed=11)
    spots = assert_same_spots(frame)
    assert np.count_nonzero(frame > spots.background_dn + 6 * spots.noise_dn) > 1 << 16
    assert len(spots) > 250


def test_frames_of_other_sizes_and_threads_do_not_share_results():
    """The per-thread frame buffers are rebuilt for another size and are never shared."""
    small, large = FRAMES["random field"](), render_spots(grid(), 9000.0, (600, 800), seed=5)
    expected = {id(f): detect_spots(f, saturation_dn=4095) for f in (small, large)}
    for frame in (large, small, large, small):
        again = detect_spots(frame, saturation_dn=4095)
        assert np.array_equal(again.xy_px, expected[id(frame)].xy_px)
        assert again.background_dn == expected[id(frame)].background_dn
    results, errors = [], []

    def run(frame):
        try:
            for _ in range(5):
                results.append((id(frame), detect_spots(frame, saturation_dn=4095).xy_px))
        except Exception as error:  # noqa: BLE001 - reported below
            errors.append(error)

    threads = [threading.Thread(target=run, args=(f,)) for f in (small, large, small, large)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors and len(results) == 20
    for key, xy in results:
        assert np.array_equal(xy, expected[key].xy_px)


def test_frames_smaller_than_a_window_give_no_spots():
    for shape in [(1, 1), (5, 5), (3, 40), (12, 12)]:
        frame = np.zeros(shape)
        frame[shape[0] // 2, shape[1] // 2] = 100.0
        assert len(detect_spots(frame)) == 0


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.int32, np.float32, np.float64])
def test_fast_median_is_np_median(dtype):
    rng = np.random.default_rng(0)
    for shape in [(1,), (2,), (7,), (1024,), (1025,), (5, 8), (3, 4, 33), (0, 6)]:
        for values in (rng.normal(50, 20, shape), rng.integers(0, 4, shape)):  # ties too
            values = np.clip(values, 0, None).astype(dtype)
            want = np.median(values, axis=-1)
            got = fast_median(values)
            assert np.asarray(got).dtype == np.asarray(want).dtype
            assert np.array_equal(got, want)
            copy = values.copy()
            assert np.array_equal(fast_median(copy, overwrite_input=True), want)


@pytest.mark.parametrize("dtype", [np.uint16, np.float32, np.float64])
def test_fast_median_of_many_values_is_np_median(dtype):
    """Long 1-D inputs take the bracketed selection: noise, few distinct values, one value most
    pixels share (a dark frame's background map), sorted values, odd and even counts."""
    rng = np.random.default_rng(3)
    n = BRACKET_MIN_VALUES + 1
    flat = np.full(n, 64.0)
    flat[rng.integers(0, n, n // 20)] = rng.normal(64, 2, n // 20)
    for values in (
        rng.normal(64, 3, n),
        rng.integers(60, 68, n),
        flat,
        np.sort(rng.normal(64, 3, n)),
        np.linspace(0, 1000, n),
    ):
        values = np.clip(values, 0, None).astype(dtype)
        for part in (values, values[1:]):
            want = np.median(part)
            got = fast_median(part)
            assert np.asarray(got).dtype == np.asarray(want).dtype and got == want


def test_fast_median_of_wide_unsigned_values_is_np_median():
    values = np.array([1, 2**31 + 5, 2**32 - 1, 7, 2**31], np.uint32)
    assert fast_median(values) == np.median(values) == 2**31
    assert np.array_equal(fast_median(values.reshape(1, 5)), np.median(values.reshape(1, 5), -1))


def test_fast_median_falls_back_where_the_bracket_misses(monkeypatch):
    from retina_gui.core.imaging import centroids

    values = np.random.default_rng(4).normal(64, 3, BRACKET_MIN_VALUES)
    assert centroids._bracketed_middle(values) is not None
    monkeypatch.setattr(centroids, "BRACKET_MARGIN", 0.0)  # the sample's median alone
    assert centroids._bracketed_middle(values) is None
    assert fast_median(values) == np.median(values)


def test_fast_median_gives_nan_as_np_median():
    values = np.arange(20, dtype=np.float32).reshape(2, 10)
    values[1, 3] = np.nan
    assert np.array_equal(fast_median(values), np.median(values, axis=-1), equal_nan=True)
    many = np.random.default_rng(0).normal(0, 1, BRACKET_MIN_VALUES).astype(np.float32)
    for at in (0, 7, len(many) - 1):  # one NaN, in the subsample or not
        with_nan = many.copy()
        with_nan[at] = np.nan
        assert np.isnan(fast_median(with_nan))


@pytest.mark.parametrize("shape", [(1, 50), (2, 300), (50, 1), (3, 129), (400, 600)])
def test_the_frame_is_left_as_it_was(shape):
    frame = np.random.default_rng(0).normal(100, 3, shape)
    frame[shape[0] // 2, shape[1] // 2] += 500
    before = frame.copy()
    detect_spots(frame)
    assert np.array_equal(frame, before)
