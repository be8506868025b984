"""Attitude errors as the paper defines them, on hand-made rotations with known errors, the
campaign summary and its figures."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky.figures import write_attitude_figures
from retina_gui.core.hil.sky.scoring import (
    FrameScore,
    attitude_errors,
    attitude_summary,
    frame_score,
)

ARCSEC = math.radians(1 / 3600)


def turned_in_camera(true, rotvec_arcsec):
    """The estimate [B^N] = R(rotvec) [BN]: `true` turned about camera-frame axes."""
    return Rotation.from_rotvec(np.asarray(rotvec_arcsec, dtype=float) * ARCSEC) * true


def test_a_turn_about_the_boresight_is_about_boresight_error_only():
    true = Rotation.random(random_state=3)
    errors = attitude_errors(true, turned_in_camera(true, [0, 0, 10]))
    assert errors.about_boresight_arcsec[0] == pytest.approx(10, abs=1e-6)
    assert errors.cross_boresight_arcsec[0] == pytest.approx(0, abs=1e-6)
    assert errors.ape_arcsec[0] == pytest.approx(10, abs=1e-6)


def test_a_tilt_of_the_boresight():
    """About b1 by 10": b3 and b2 move 10", b1 stays: cross 10", about (0 + 10) / 2 = 5"."""
    true = Rotation.random(random_state=4)
    errors = attitude_errors(true, turned_in_camera(true, [10, 0, 0]))
    assert errors.cross_boresight_arcsec[0] == pytest.approx(10, abs=1e-6)
    assert errors.about_boresight_arcsec[0] == pytest.approx(5, abs=1e-6)
    assert errors.ape_arcsec[0] == pytest.approx(10, abs=1e-6)


def test_errors_are_vectorised_over_frames():
    true = Rotation.random(50, random_state=5)
    turns = np.column_stack([np.zeros(50), np.linspace(0, 30, 50), np.linspace(0, 200, 50)])
    errors = attitude_errors(true, turned_in_camera(true, turns))
    assert errors.cross_boresight_arcsec == pytest.approx(np.linspace(0, 30, 50), abs=1e-5)
    assert errors.ape_arcsec == pytest.approx(np.hypot(turns[:, 1], turns[:, 2]), abs=1e-5)
    assert attitude_errors(true, true).about_boresight_arcsec == pytest.approx(np.zeros(50))


def test_frame_score_and_its_json_form():
    true = Rotation.random(random_state=6)
    score = frame_score(true, turned_in_camera(true, [0, 0, 20]))
    assert score.solved and score.about_boresight_arcsec == pytest.approx(20, abs=1e-6)
    assert score.as_dict()["solved"] is True
    unsolved = frame_score(true, None)
    assert not unsolved.solved and math.isnan(unsolved.ape_arcsec)
    assert unsolved.as_dict() == {
        "solved": False,
        "cross_boresight_arcsec": None,
        "about_boresight_arcsec": None,
        "ape_arcsec": None,
    }


def test_summary_counts_unsolved_frames_in_solved_pct_only():
    true = Rotation.random(random_state=7)
    scores = [
        frame_score(true, turned_in_camera(true, [1, 0, 0])),
        frame_score(true, turned_in_camera(true, [0, 2, 0])),
        frame_score(true, turned_in_camera(true, [0, 0, 400])),  # APE 400" > 300"
        frame_score(true, None),
    ]
    summary = attitude_summary(scores)
    assert summary["frames"] == 4
    assert summary["solved_pct"] == pytest.approx(75)
    assert summary["ape_over_300_pct"] == pytest.approx(100 / 3)  # of the solved frames
    cross = summary["cross_boresight_arcsec"]
    assert set(cross) == {"p50", "p95", "p99", "max"}
    assert cross["max"] == pytest.approx(2, abs=1e-6)
    assert cross["p50"] == pytest.approx(1, abs=1e-6)
    assert summary["about_boresight_arcsec"]["max"] == pytest.approx(400, abs=1e-5)


def test_summary_of_no_solved_frame():
    summary = attitude_summary([FrameScore(False), FrameScore(False)])
    assert summary == {
        "frames": 2,
        "solved_pct": 0.0,
        "ape_over_300_pct": None,
        "cross_boresight_arcsec": None,
        "about_boresight_arcsec": None,
    }
    assert attitude_summary([])["frames"] == 0


def test_figures_are_written(tmp_path):
    rng = np.random.default_rng(0)
    scores = [FrameScore(True, c, a, math.hypot(c, a)) for c, a in rng.rayleigh(1, (200, 2))]
    paths = write_attitude_figures(tmp_path / "out", "run", scores + [FrameScore(False)], 28.4)
    assert [p.name for p in paths] == [
        "run_cross_boresight_pdf_cdf.png",
        "run_about_boresight_pdf_cdf.png",
    ]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    with pytest.raises(RetinaError, match="no frame was solved"):
        write_attitude_figures(tmp_path, "none", [FrameScore(False)])
