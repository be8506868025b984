"""Limb points an algorithm gives for a Moon frame: the ellipse fitted to them is the limb's,
their distances to the intended limb are measured, and a results CSV of points reads back."""

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.algorithm import (
    fitted_ellipse,
    limb_point_errors_px,
    limb_score,
    read_results,
)
from retina_gui.core.hil.scenes import Ellipse

TRUTH = {"centre_px": [1020.5, 760.25], "radii_px": [310.0, 240.0], "angle_deg": 32.0}
LIMB = Ellipse(np.array(TRUTH["centre_px"]), np.array(TRUTH["radii_px"]), TRUTH["angle_deg"])


@pytest.mark.parametrize("angle", [0.0, 32.0, 95.0, 161.0])
def test_the_fitted_ellipse_is_the_one_the_points_lie_on(angle):
    limb = Ellipse(LIMB.centre_px, LIMB.radii_px, angle)
    found = fitted_ellipse(limb.points(200)[20:140])  # a lit crescent, not the whole limb
    assert np.allclose(found.centre_px, limb.centre_px, atol=1e-2)
    assert np.allclose(found.radii_px, limb.radii_px, atol=1e-2)
    assert (found.angle_deg - angle + 90) % 180 - 90 == pytest.approx(0, abs=1e-3)


def test_points_off_the_limb_score_their_distance():
    on = LIMB.points(90)
    outward = (on - LIMB.centre_px) / np.linalg.norm(on - LIMB.centre_px, axis=1, keepdims=True)
    assert np.abs(limb_point_errors_px(TRUTH, on)).max() < 1e-9
    errors = limb_point_errors_px(TRUTH, on + 2.0 * outward)
    assert errors == pytest.approx(np.full(90, 2.0), abs=0.02)  # along the ray, near the normal
    truth = TRUTH | {"arcsec_per_px": 28.5}
    score = limb_score(truth, on + 2.0 * outward + [3.0, 0.0])
    assert score["limb_points"] == 90 and score["point_rms_px"] > 2.0
    assert score["centre_error_px"] == pytest.approx(3.0, abs=0.05)
    assert score["radius_error_px"] == pytest.approx(2.0, abs=0.05)


def test_a_results_file_of_limb_points_reads_back_by_frame(tmp_path):
    path = tmp_path / "limb.csv"
    points = LIMB.points(12)
    rows = [f"0,{x},{y}" for x, y in points] + [f"2,{x},{y}" for x, y in points[:6]] + ["1,,"]
    path.write_text("frame,x,y\n" + "\n".join(rows) + "\n")
    found = read_results(path)
    assert set(found) == {0, 1, 2} and found[1] is None
    assert np.array_equal(found[0], points) and found[2].shape == (6, 2)
    path.write_text("frame,x,y\n0,1,2\n0,3,4\n")
    with pytest.raises(RetinaError, match="frame 0: 2 limb points; an ellipse needs at least 5"):
        read_results(path)
    path.write_text("frame,x,y\n" + "\n".join(rows[:12]) + "\n0,,\n")
    with pytest.raises(RetinaError, match="frame 0 has limb points and is unsolved"):
        read_results(path)
