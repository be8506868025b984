"""Tolerance analysis: trials of the traced twin within the mounting tolerances, calibrated and
validated as the bench is; the sensitivity finds a loosened tolerance; the file and the command
refuse bad input with the fix."""

import json

import numpy as np
import pytest

from retina_gui.cli import main
from retina_gui.core.errors import RetinaError
from retina_gui.core.tolerance.analysis import tolerance_analysis
from retina_gui.core.tolerance.tolerances import Tolerances, load_tolerances


@pytest.fixture(scope="module")
def calibrated():
    return tolerance_analysis("retina-final", 25.0, 1, workers=2)  # it and the reference at once


def test_a_calibrated_trial_stays_near_the_nominal_twin_and_within_the_paper(calibrated):
    nominal, (trial,) = calibrated.nominal, calibrated.trials
    # the perfectly mounted twin sees the screen on the whole sensor, nothing drawn for it
    assert nominal.coverage == 1.0 and not any(nominal.drawn.values())
    # the paper's figures (5 arcsec calibration residual, 8 compensated) hold with the errors
    for result in (nominal, trial):
        assert 0.3 < result.calibration_p99_arcsec < 5.0
        assert 0.3 < result.compensated_p99_arcsec < 8.0
        assert 5.0 < result.worst_spot_rms_um < 60.0 and result.spot_rms_um[0] > 0
    # the mounting errors move the best focus: the focus found moves the screen stage; the
    # centring moved the screen mount, and the whole sensor sees the screen
    assert 0.01 < abs(trial.focus_mm) < 2.0
    assert trial.centring_mm is not None and np.hypot(*trial.centring_mm) > 0.05
    assert trial.coverage == nominal.coverage == 1.0
    assert all(0 < fraction < 2 for fraction in trial.drawn.values())
    summary = calibrated.summary()["calibration_p99_arcsec"]
    assert summary["p50"] == trial.calibration_p99_arcsec
    assert summary["nominal"] == nominal.calibration_p99_arcsec


def test_the_sensitivity_ranks_a_loosened_tolerance_first():
    loose = Tolerances().loosened("element_tilt_deg", 10.0)  # 1 deg in the tubes
    report = tolerance_analysis("retina-final", 25.0, 12, loose, calibrate=False, workers=2)
    assert len(report.trials) == 12 and not report.cancelled
    spot = [row for row in report.sensitivity() if row["figure"] == "worst_spot_rms_um"]
    assert spot[0]["tolerance"] == "element_tilt_deg"
    assert spot[0]["share"] > 2 * spot[1]["share"]
    assert spot[0]["slope_per_tolerance"] > 0  # more tilt, wider spots
    widths = [t.worst_spot_rms_um for t in report.trials]
    assert np.median(widths) > 1.1 * report.nominal.worst_spot_rms_um


def test_tolerance_files_and_the_command_refuse_bad_input(tmp_path, capsys):
    path = tmp_path / "tolerances.toml"
    path.write_text("format_version = 1\n[tolerances]\nelement_tilt_deg = 0.2\n")
    assert load_tolerances(path) == Tolerances(element_tilt_deg=0.2)
    for text, problem in (
        ("[tolerances]\nelement_tilt = 1.0\n", "unknown key"),
        ("[tolerances]\ndecentre_mm = -1.0\n", r"must be in \[0, 10\] mm"),
        ("[tolerances]\ntilt_deg = 'a'\n", "tilt_deg"),
    ):
        path.write_text(f"format_version = 1\n{text}")
        with pytest.raises(RetinaError, match=problem):
            load_tolerances(path)
    with pytest.raises(RetinaError, match="no tolerance named"):
        Tolerances().loosened("tilt", 2.0)
    base = ["tolerance", "--design", "retina-final", "--trials", "1"]
    assert main([*base, "--objective", "35"]) == 2
    assert "use one of 25, 50" in capsys.readouterr().err
    assert main([*base, "--objective", "25", "--tolerances", str(path)]) == 2
    assert "tilt_deg" in capsys.readouterr().err
    out = tmp_path / "report.json"
    code = main([*base, "--objective", "25", "--no-calibration", "--out", str(out), "--json"])
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert code == 0 and printed == written
    assert written["kind"] == "tolerance-analysis" and written["trials_run"] == 1
    assert written["summary"]["coverage"]["nominal"] == 1.0
    assert written["nominal"]["calibration_p99_arcsec"] is None  # --no-calibration
