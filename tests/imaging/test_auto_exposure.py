"""Auto-exposure on the simulated camera: the percentile pixel reaches the target level."""

import numpy as np
import pytest

from hardware.profile import load_bench
from retina_gui.core.calibration.patterns import pattern_frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging.auto_exposure import auto_expose, percentile_level, spot_peak_level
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
    else:  # an extended scene: the frame percentile sets it, as the "frame" criterion does
        assert frame_level == pytest.approx(0.6, rel=0.1)
