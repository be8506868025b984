"""The traced twin's costs beside baselines in the same run: the traced optics of one stage state
(chief rays aimed on the 25 x 17 grid, pupil bundles on 9 x 7, the splines) beside one plain trace
of the chief grid's rays through the posed lenses; one tolerance trial without calibration (open
the twin, focus the screen stage, centre the screen, spot table, coverage; the settle time
measured once, as the analysis does) beside opening the bench alone."""

import numpy as np
import pytest

from hardware.presets import load_camera_preset
from hardware.profile import load_bench
from hardware.twin_optics import TwinPose
from retina_gui.core.design.tracer import Rays
from retina_gui.core.design.twin_optics import CHIEF_GRID, open_design_twin
from retina_gui.core.tolerance.analysis import TrialTask, run_trial, settle_ms, trial_profile
from retina_gui.core.tolerance.tolerances import Tolerances

HALF_MM = (9.216, 5.76)


@pytest.fixture(scope="module")
def twin():
    return open_design_twin("retina-final", load_camera_preset("cam-25mm"))


@pytest.mark.benchmark(group="twin")
def test_traced_optics_of_one_stage_state(benchmark, ratio_to_baseline, twin):
    pose = TwinPose(twin.nominal_positions_mm(11.52))
    poses = twin._poses(pose)
    count = CHIEF_GRID[0] * CHIEF_GRID[1]
    rays = Rays(
        np.column_stack([np.zeros((count, 2)), np.zeros(count)]),
        np.tile([0.0, 0.0, 1.0], (count, 1)),
        np.ones(count, dtype=np.intp),
        np.ones(count, dtype=bool),
    )
    built = benchmark.pedantic(twin.traced_map, args=(pose, HALF_MM), rounds=5, iterations=1)
    assert built.transmission(np.zeros((1, 2)))[0] == 1.0
    ratio = ratio_to_baseline(
        lambda: twin.traced_map(pose, HALF_MM),
        lambda: twin._trace(poses, rays, clip=False),
        "one trace of the chief grid's rays",
        rounds=5,
    )
    assert ratio is None or ratio > 1.0


@pytest.mark.benchmark(group="twin")
def test_one_tolerance_trial_without_calibration(benchmark, ratio_to_baseline, tmp_path):
    settle = settle_ms("retina-final", "cam-25mm")
    text = trial_profile("retina-final", "cam-25mm", Tolerances(), settle)
    task = TrialTask(text, Tolerances(), 1, calibrate=False)
    profile = tmp_path / "trial.toml"
    profile.write_text(text)
    result = benchmark.pedantic(run_trial, args=(task,), rounds=2, iterations=1)
    assert result.coverage == 1.0 and result.centring_mm is not None  # centred
    ratio_to_baseline(
        lambda: run_trial(task),
        lambda: load_bench(str(profile), seed=1).close(),
        "opening the trial's bench",
        rounds=2,
    )
