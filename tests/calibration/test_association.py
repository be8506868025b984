import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from retina_gui.core.calibration.association import associate
from retina_gui.core.errors import RetinaError

WIDTH, HEIGHT = 2048, 1536
AMBIGUOUS_PX = 3.0


def jittered_grid(step: float = 40.0, jitter: float = 8.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(-100, WIDTH + 100, step), np.arange(-100, HEIGHT + 100, step))
    grid = np.column_stack([x.ravel(), y.ravel()]).astype(float)
    return grid + rng.uniform(-jitter, jitter, grid.shape)


def bench_like_warp(xy, rotation_deg, scale, shift, k1=2e-8):
    centre = np.array([(WIDTH - 1) / 2, (HEIGHT - 1) / 2])
    theta = np.radians(rotation_deg)
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    d = xy - centre
    r2 = np.sum(d**2, axis=1, keepdims=True)
    return centre + scale * (d * (1 + k1 * r2)) @ rotation.T + np.asarray(shift)


def scenario(rotation_deg, scale, shift, missing=0.10, spurious=0.05, seed=0):
    rng = np.random.default_rng(seed)
    predicted = jittered_grid(seed=seed)
    truth = bench_like_warp(predicted, rotation_deg, scale, shift)
    truth += rng.normal(0, 0.05, truth.shape)
    in_frame = np.flatnonzero(
        (truth[:, 0] > 5)
        & (truth[:, 0] < WIDTH - 6)
        & (truth[:, 1] > 5)
        & (truth[:, 1] < HEIGHT - 6)
    )
    kept = rng.choice(in_frame, int(round(len(in_frame) * (1 - missing))), replace=False)
    extra = rng.uniform([0, 0], [WIDTH, HEIGHT], (int(spurious * len(kept)), 2))
    # a spurious spot where a missing dot's spot would be is that dot's spot to any matcher
    extra = extra[cKDTree(truth).query(extra)[0] > AMBIGUOUS_PX]
    spots = np.vstack([truth[kept], extra])
    order = rng.permutation(len(spots))
    spot_source = np.concatenate([kept, np.full(len(extra), -1)])[order]
    return predicted, spots[order], spot_source, kept


def check(predicted, spots, spot_source, kept):
    result = associate(predicted, spots, (WIDTH, HEIGHT))
    assert np.array_equal(spot_source[result.spot_index], result.dot_index)  # no wrong pair
    assert len(result) >= 0.97 * len(kept)
    spurious = np.flatnonzero(spot_source == -1)
    assert set(spurious) <= set(result.unmatched_spots)
    missing = np.setdiff1d(np.arange(len(predicted)), kept)
    reported = np.union1d(result.unmatched_dots, result.outside_dots)
    assert set(missing) <= set(reported)
    assert np.max(np.abs(result.residual_px)) < 0.5
    return result


def test_survives_one_degree_rotation_five_percent_scale_missing_and_spurious_spots():
    check(*scenario(rotation_deg=1.0, scale=1.05, shift=(120.0, -75.0)))


def test_survives_shrinking_scale_and_opposite_rotation():
    check(*scenario(rotation_deg=-1.0, scale=0.95, shift=(-60.0, 140.0), seed=3))


@settings(max_examples=10, deadline=None)
@given(
    rotation=st.floats(-1.0, 1.0),
    scale=st.floats(0.95, 1.05),
    shift_x=st.floats(-150, 150),
    shift_y=st.floats(-150, 150),
    seed=st.integers(0, 1000),
)
def test_association_is_never_wrong_over_the_error_envelope(
    rotation, scale, shift_x, shift_y, seed
):
    check(*scenario(rotation, scale, (shift_x, shift_y), seed=seed))


def test_dots_predicted_outside_the_frame_are_reported_as_outside():
    predicted, spots, source, kept = scenario(0.2, 1.0, (300.0, 0.0), missing=0.0, spurious=0.0)
    result = associate(predicted, spots, (WIDTH, HEIGHT))
    assert len(result.outside_dots) > 0
    assert len(result.unmatched_dots) < 0.01 * len(predicted)


def test_too_few_spots_is_a_clear_error():
    with pytest.raises(RetinaError, match="exposure"):
        associate(jittered_grid(), np.zeros((3, 2)), (WIDTH, HEIGHT))


def test_pooled_matches_report_the_unmatched_dots_and_spots_by_position():
    from retina_gui.core.calibration.patterns import DotPattern
    from retina_gui.core.calibration.pipeline import match_captures

    predicted, spots, source, kept = scenario(0.5, 1.02, (30.0, -20.0), missing=0.1, spurious=0.05)
    pattern = DotPattern("p", predicted * 0.5, np.arange(len(predicted)))  # "screen" positions
    matches = match_captures([pattern], [spots], [predicted], (WIDTH, HEIGHT))
    assert len(matches.dots_px) == len(kept)
    assert matches.unmatched_spots == len(matches.unmatched_spots_px) == np.sum(source == -1)
    lost = {tuple(p) for p in matches.unmatched_dots_px}
    missing = np.setdiff1d(np.arange(len(predicted)), kept)
    assert lost <= {tuple(p) for p in pattern.dots_px[missing]}
    assert matches.unmatched_dots + matches.outside_dots == len(missing)
