"""Auto-exposure on the simulated camera: the percentile pixel reaches the target level."""

import numpy as np
import pytest

from hardware.base import Frame
from hardware.profile import load_bench
from retina_gui.core.calibration.patterns import pattern_frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.auto_exposure import (
    auto_expose,
    percentile_level,
    saturation_dn,
    spot_peak_level,
)
from retina_gui.core.imaging.display_patterns import render_pattern


@pytest.fixture(scope="module")
def bench():
    bench = load_bench("sim", seed=2)
    display = bench.display
    bench.show(render_pattern("grid", display.width, display.height, display.bit_depth))
    yield bench
    bench.close()


@pytest.mark.parametrize("start_us", [20.0, 200000.0])  # far too short, saturated
def test_converges_from_either_side(bench, start_us):
    bench.camera.set_exposure(start_us)
    result = auto_expose(bench.camera, target_level=0.6, percentile=99.5, tolerance=0.05)
    assert result.converged, result.reason
    assert result.level == pytest.approx(0.6, rel=0.05)
    assert percentile_level(result.frame, 99.5) == pytest.approx(result.level)
    assert bench.camera.exposure_us == pytest.approx(result.exposure_us)
    assert result.iterations <= 10


def test_a_blank_display_exhausts_the_range_and_says_so(bench):
    display = bench.display
    bench.show(np.zeros((display.height, display.width), dtype=np.uint8))
    try:
        bench.camera.set_exposure(1000.0)
        result = auto_expose(bench.camera, target_level=0.7, percentile=99.9, max_iterations=12)
    finally:
        bench.show(render_pattern("grid", display.width, display.height, display.bit_depth))
    assert not result.converged
    assert "longest exposure" in result.reason or "not settled" in result.reason


def test_bad_targets_are_refused(bench):
    with pytest.raises(RetinaError, match="target"):
        auto_expose(bench.camera, target_level=1.2)
    with pytest.raises(RetinaError, match="percentile"):
        auto_expose(bench.camera, percentile=0)


def sparse_dots(display) -> np.ndarray:
    x, y = np.meshgrid(np.arange(700, 1200, 60), np.arange(300, 900, 60))
    return pattern_frame(
        np.column_stack([x.ravel(), y.ravel()]), display.width, display.height, 255
    )


@pytest.mark.parametrize("start_us", [300.0, 200000.0])  # dim, saturated
def test_the_spot_criterion_brings_sparse_dot_peaks_to_the_target(bench, start_us):
    display = bench.display
    image = sparse_dots(display)
    bench.camera.set_exposure(start_us)

    def show_and_grab():
        bench.show(image)
        return bench.camera.grab()

    result = auto_expose(bench.camera, 0.6, tolerance=0.1, criterion="spots", grab=show_and_grab)
    assert result.converged, result.reason
    level, saturated = spot_peak_level(result.frame, 95.0)
    assert level == pytest.approx(result.level) and level == pytest.approx(0.6, rel=0.1)
    assert not saturated
    # a frame percentile would read the dark background between the sparse dots
    assert percentile_level(result.frame, 99.9) < 0.3
    assert bench.camera.exposure_us == pytest.approx(result.exposure_us)


def test_the_spot_criterion_names_a_blank_display(bench):
    display = bench.display
    bench.show(np.zeros((display.height, display.width), dtype=np.uint8))
    try:
        with pytest.raises(RetinaError, match="no spot is visible"):
            auto_expose(bench.camera, criterion="spots")
        with pytest.raises(RetinaError, match="criterion"):
            auto_expose(bench.camera, criterion="edges")
    finally:
        bench.show(render_pattern("grid", display.width, display.height, display.bit_depth))


@pytest.mark.parametrize("scene", ["sparse dots", "grid"])
def test_the_auto_criterion_exposes_any_scene_without_clipping_it(bench, scene):
    display = bench.display
    image = (
        sparse_dots(display)
        if scene == "sparse dots"
        else render_pattern("grid", display.width, display.height, display.bit_depth)
    )
    bench.camera.set_exposure(200000.0)

    def show_and_grab():
        bench.show(image)
        return bench.camera.grab()

    result = auto_expose(bench.camera, 0.6, tolerance=0.1, criterion="auto", grab=show_and_grab)
    assert result.converged, result.reason
    frame_level = percentile_level(result.frame, 99.9)
    if scene == "sparse dots":  # the spots set the level: the frame percentile is background
        level, saturated = spot_peak_level(result.frame, 95.0)
        assert level == pytest.approx(0.6, rel=0.1) and not saturated and frame_level < 0.3
    else:  # an extended scene: the higher of the frame percentile and the isolated features'
        # peaks (the grid's few isolated marks, once its image fills the sensor) sets it
        try:
            peaks, _ = spot_peak_level(result.frame, 95.0)
        except RetinaError:
            peaks = 0.0
        assert max(frame_level, peaks) == pytest.approx(0.6, rel=0.1)
    assert result.frame.data.max() < saturation_dn(result.frame.bit_depth)  # nothing clipped


class StarCamera:
    """A linear 12-bit camera looking at 100 Gaussian stars, two of magnitude 0 and 98 of 3-6,
    clipped at full scale: the two clip long before the 95th percentile of the peaks reaches 0.6
    of full scale."""

    exposure_range_us = (10.0, 1e6)
    bit_depth = 12

    def __init__(self, exposure_us: float) -> None:
        self.exposure_us = exposure_us
        rng = np.random.default_rng(4)
        y, x = np.mgrid[0:480, 0:640]
        self.scene = np.zeros((480, 640))
        for cx, cy, m in zip(
            np.linspace(30, 610, 10).repeat(10), np.tile(np.linspace(30, 450, 10), 10),
            np.concatenate([[0.0, 0.0], rng.uniform(3.0, 6.0, 98)]), strict=True,
        ):  # fmt: skip
            self.scene += 10 ** (-0.4 * m) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / 4)
        self.grabs = 0

    def set_exposure(self, exposure_us: float) -> None:
        self.exposure_us = float(exposure_us)

    def grab(self) -> Frame:
        self.grabs += 1
        dn = np.minimum(40 + self.scene * self.exposure_us, 4095).astype(np.uint16)
        return Frame(dn, 0.0, self.exposure_us, 0.0, self.grabs, 12)


def clipped_share(frame: Frame) -> float:
    from retina_gui.core.imaging.centroids import detect_spots

    spots = detect_spots(frame.data)
    return float(np.mean(spots.peak_dn >= saturation_dn(12)))


@pytest.mark.parametrize("start_us", [20000.0, 100.0])  # saturated, dim
def test_spots_that_clip_before_the_target_settle_just_below_saturation(start_us):
    # the brightest stars clip from ~3970 us on (3973 DN over the 40 DN dark level)
    camera = StarCamera(start_us)
    result = auto_expose(camera, 0.6, criterion="spots", tolerance=0.2, max_iterations=10)
    assert result.converged and "just below saturation" in result.reason
    assert clipped_share(result.frame) == 0.0
    assert 3970 / 1.2 < result.exposure_us < 3970  # within the tolerance of the clip
    assert camera.grabs <= 8  # no swinging across saturation


def test_a_share_of_clipped_spots_may_be_allowed_for_a_star_field():
    camera = StarCamera(20000.0)
    result = auto_expose(camera, 0.6, criterion="spots", tolerance=0.2, saturated_share=0.05)
    assert result.converged and result.reason == "on target"
    assert clipped_share(result.frame) == 0.02  # the two magnitude-0 stars
    assert result.exposure_us > 5 * 3970  # exposed for the faint stars
