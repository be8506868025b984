"""Focusing the screen stage on the dot grid's spots (retina_gui.core.focusing), graded with the
twin's truth: the stage ends where the truth's spots over the field are smallest."""

from contextlib import closing

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.alignment import alignment_dots_px
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.errors import RetinaError
from retina_gui.core.focusing import focus_screen, parabola_vertex


def truth_focus_mm(bench, start_mm: float) -> float:
    """Where the truth's median spot sigma over the dots the focusing shows is least (the
    criterion the images measure: a field-curved system's best focus depends on it)."""
    stage, display = bench.stages["screen"], bench.display
    seen = visible_region(screen_camera_for_bench(bench), bench.camera.intrinsics)
    shown = alignment_dots_px(display.width, display.height, seen=seen)

    def blur(z: float) -> float:
        stage.move_to(z)
        stage.wait()
        return float(np.median(truth.spot_sigma_px(bench, shown)))

    found = minimize_scalar(
        blur, bounds=(start_mm - 2, start_mm + 2), method="bounded", options={"xatol": 0.005}
    )
    return float(found.x)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_screen_stage_ends_where_the_truths_spots_are_smallest(seed):
    with closing(load_bench("sim", seed=seed)) as bench:
        stage = bench.stages["screen"]
        start = stage.position_mm
        best = truth_focus_mm(bench, start)
        stage.move_to(start + 1.0)  # an operator's first guess a millimetre off
        stage.wait()
        exposure = bench.camera.exposure_us
        focus = focus_screen(bench, screen_camera_for_bench(bench))
        assert bench.camera.exposure_us == exposure  # put back
    assert stage.position_mm == focus.position_mm
    # the parabola's vertex on a flat, noisy minimum: 0.01-0.10 mm on seeds 1, 2, 4 and 9
    assert focus.position_mm == pytest.approx(best, abs=0.15)
    sigmas = [sigma for _, sigma in focus.samples]
    assert len(sigmas) == 9 and focus.spot_sigma_px <= min(sigmas[:5])


def test_the_vertex_is_the_parabolas_or_the_best_sample():
    z = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    assert parabola_vertex(z, np.sqrt(1 + 4 * (z - 0.2) ** 2)) == pytest.approx(0.2)
    # no minimum among the samples (a falling slope): the best one, within the range
    assert parabola_vertex(z, np.sqrt(5 - 2 * z)) == 1.0
    with pytest.raises(RetinaError, match="focus metric failed"):
        parabola_vertex(z, [np.nan, np.nan, 1.0, np.nan, 2.0])
