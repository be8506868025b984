"""Mutation fuzz of the calibration capture .npz (a session's internal file): every mutant is
refused naming the file (the acquisition then sets it aside and acquires it again) or sane."""

import numpy as np
from fuzzing import array_mutants, assert_held, byte_mutants, fuzz_settings, npz_bytes
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.calibration.acquisition import Capture, _save_spots, load_capture
from retina_gui.core.imaging.centroids import Spots

EXAMPLES = 300
NAME = "calibration-0-0-0.npz"
rng = np.random.default_rng(3)
SPOTS = Spots(
    xy_px=rng.uniform(0, 2000, (40, 2)),
    flux_dn=rng.uniform(1e3, 1e5, 40),
    peak_dn=rng.uniform(100, 4000, 40),
    area_px=rng.integers(3, 50, 40),
    snr=rng.uniform(10, 500, 40),
    background_dn=64.2,
    noise_dn=2.1,
    rejected_xy_px=rng.uniform(0, 2000, (3, 2)),
    rejected_reason=np.array(["edge", "small", "merged"]),
)
CAPTURE = Capture("calibration-0-0-0", SPOTS, 10000.0, 22.0, 12.5)


def valid_arrays(tmp_path_factory=None) -> dict[str, np.ndarray]:
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / NAME
        _save_spots(path, CAPTURE)
        with np.load(path) as archive:
            return {name: archive[name] for name in archive.files}


ARRAYS = valid_arrays()
MUTANTS = st.one_of(byte_mutants(npz_bytes(ARRAYS)), array_mutants(ARRAYS, npz_bytes))


def use(found: Capture) -> None:
    """Spots the association can take: N x 2 finite positions with one flux, peak and area each."""
    spots = found.spots
    n = len(spots.xy_px)
    assert spots.xy_px.shape == (n, 2) and np.all(np.isfinite(spots.xy_px))
    assert spots.flux_dn.shape == spots.peak_dn.shape == spots.area_px.shape == (n,)
    assert len(spots.rejected_reason) == len(spots.rejected_xy_px)
    assert np.isfinite(found.exposure_us) and found.exposure_us > 0
    assert np.isfinite(spots.background_dn) and spots.noise_dn >= 0


def test_a_valid_capture_reads_back_identically(tmp_path):
    _save_spots(tmp_path / NAME, CAPTURE)
    found = load_capture(tmp_path / NAME)
    assert np.array_equal(found.spots.xy_px, SPOTS.xy_px) and found.exposure_us == 10000.0
    assert found.spots.rejected_reason.tolist() == ["edge", "small", "merged"]
    use(found)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_calibration_capture(data):
    assert_held(NAME, data, load_capture, use)
