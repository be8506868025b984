"""The calibration wizard on the simulated bench: a full run to a saved file, cancel and resume."""

import json
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtWidgets import QWizard

from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.intrinsics import save_opencv_intrinsics
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.ui.calibration.wizard import CalibrationPanel
from retina_gui.ui.workbench import Workbench

PAPER_RESIDUAL_P99_ARCSEC = 5.0  # section 5.2: > 99 % of the points below 5 arcsec
SUBPIXEL_P99_ARCSEC = 6.0  # section 5.3 gives 8 arcsec; the simulated bench does better


@pytest.fixture
def panel(shown_panel):
    return shown_panel(CalibrationPanel)


def captured(session: Path) -> int:
    return sum(1 for p in session.glob("*.npz") if not p.name.endswith(".frame.npz"))


def go_to_acquisition(panel, qtbot, session: Path, split: int) -> None:
    wizard = panel.wizard
    assert wizard.currentPage() is panel.page("start") and panel.page("start").new.isChecked()
    wizard.next()
    qtbot.waitUntil(panel.page("intrinsics").isComplete)
    wizard.next()
    patterns = panel.page("patterns")
    patterns.split.setValue(split)
    qtbot.waitUntil(lambda: patterns.counts.text().startswith(f"{split * split} patterns"))
    wizard.next()
    assert wizard.currentPage() is panel.page("acquisition")
    panel.page("acquisition").session.setText(str(session))


def fit_from_acquisition(panel, qtbot):
    wizard = panel.wizard
    wizard.next()
    review = panel.page("review")
    qtbot.waitUntil(review.isComplete, timeout=30000)
    wizard.next()
    qtbot.waitUntil(panel.page("fit").isComplete, timeout=30000)
    return panel.state.run.calibration


def test_whole_wizard_saves_a_calibration_meeting_the_paper(panel, qtbot, tmp_path, heartbeat):
    heartbeat.start()
    session = tmp_path / "session"
    go_to_acquisition(panel, qtbot, session, split=2)
    acquisition = panel.page("acquisition")
    acquisition.start_button.click()
    qtbot.waitUntil(acquisition.isComplete, timeout=60000)
    assert captured(session) == 4 and len(list(session.glob("*.frame.npz"))) == 4
    assert acquisition.view.image.image is not None  # the live thumbnail showed a frame
    fit_from_acquisition(panel, qtbot)
    review = panel.page("review")
    assert "matched dots" in review.counts.text()
    assert review.view.marker_counts["matched"] > 1000
    panel.wizard.next()
    validation = panel.page("validation")
    validation.points.setValue(1000)
    validation.validate_button.click()
    qtbot.waitUntil(lambda: len(panel.state.validations) == 2, timeout=60000)
    panel.wizard.next()
    save = panel.page("save")
    default = Path(save.path.text())
    assert default.parent == session and default.name.startswith("calibration-sim-seed1-")
    with qtbot.waitSignal(panel.saved, timeout=5000) as saved:
        panel.wizard.button(QWizard.WizardButton.FinishButton).click()
    path = Path(saved.args[0])
    assert path == default and panel.workbench.calibration is not None
    heartbeat.assert_no_stall()

    calibration = load_calibration(path)
    stats = calibration.statistics
    assert stats["residual_arcsec"]["p99"] <= PAPER_RESIDUAL_P99_ARCSEC
    assert stats["points"] > 4000
    validation_stats = stats["validation"]
    assert validation_stats["subpixel"]["error_arcsec"]["p99"] <= SUBPIXEL_P99_ARCSEC
    assert validation_stats["pixelic"]["error_arcsec"]["p99"] <= stats["screen_ifov_arcsec"]
    assert calibration.metadata["seed"] == 1 and calibration.metadata["bench"] == "sim"
    assert json.loads(path.read_text())["format_version"] == 1


def test_finish_comes_back_to_a_start_page_that_validates_the_current_calibration(
    panel, qtbot, tmp_path, seed1_calibration
):
    wizard, start = panel.wizard, panel.page("start")
    assert not start.validate.isEnabled()  # nothing to validate yet
    panel.workbench.set_calibration("seed-1.json", calibration=seed1_calibration)
    assert start.validate.isEnabled() and "seed-1.json" in start.current.text()
    start.validate.setChecked(True)
    wizard.next()
    validation = panel.page("validation")
    assert wizard.currentPage() is validation and validation.isFinalPage()
    validation.points.setValue(300)
    validation.validate_button.click()
    qtbot.waitUntil(lambda: len(panel.state.validations) == 2, timeout=60000)
    p99 = panel.state.validations["subpixel"].statistics["error_arcsec"]["p99"]
    assert p99 <= SUBPIXEL_P99_ARCSEC and "subpixel: " in validation.summary.text()
    wizard.button(QWizard.WizardButton.FinishButton).click()
    assert wizard.isVisible() and wizard.currentPage() is start  # no blank page
    assert panel.state.validations == {}
    start.new.setChecked(True)
    wizard.next()  # and a new calibration can start right away
    assert wizard.currentPage() is panel.page("intrinsics")


def test_cancelled_acquisition_resumes_without_acquiring_again(panel, qtbot, tmp_path):
    session = tmp_path / "session"
    go_to_acquisition(panel, qtbot, session, split=3)
    acquisition = panel.page("acquisition")
    acquisition.start_button.click()
    qtbot.waitUntil(lambda: captured(session) >= 2, timeout=30000)
    acquisition.cancel_button.click()
    qtbot.waitUntil(lambda: not acquisition.running, timeout=30000)
    assert not acquisition.isComplete()
    assert "cancelled" in acquisition.message.text()
    first = captured(session)
    assert 2 <= first < 9

    acquisition.start_button.click()  # the same session directory: resume
    qtbot.waitUntil(acquisition.isComplete, timeout=60000)
    assert panel.state.loaded_from_session == first
    assert panel.state.acquired_this_run == 9 - first
    calibration = fit_from_acquisition(panel, qtbot)
    stats = calibration.statistics
    assert stats["residual_arcsec"]["p99"] <= PAPER_RESIDUAL_P99_ARCSEC
    assert calibration.metadata["patterns"] == 9
    # as good as an uninterrupted run: every dot the camera saw, in all nine patterns, matched
    shown = sum(len(pattern) for pattern in panel.state.plan.patterns) - stats["outside_dots"]
    assert stats["points"] >= 0.99 * shown  # 25-35 dots on vignetted, wide edge spots go unseen


def test_pause_holds_the_acquisition_until_resumed(panel, qtbot, tmp_path):
    session = tmp_path / "session"
    go_to_acquisition(panel, qtbot, session, split=2)
    acquisition = panel.page("acquisition")
    acquisition.start_button.click()
    acquisition.pause_button.click()
    qtbot.waitUntil(lambda: "paused" in panel.progress.label.text(), timeout=30000)
    held = captured(session)
    assert held < 4
    qtbot.wait(300)  # paused: nothing more is acquired meanwhile
    assert captured(session) == held
    acquisition.pause_button.click()
    qtbot.waitUntil(acquisition.isComplete, timeout=60000)
    assert captured(session) == 4


def test_opencv_intrinsics_file_is_checked(panel, sim_bench, tmp_path):
    page = panel.page("intrinsics")
    page.opencv.setChecked(True)
    page.path.setText(str(tmp_path / "missing.yaml"))
    assert not page.isComplete() and "does not exist" in page.message.text()
    path = save_opencv_intrinsics(sim_bench.camera.intrinsics, tmp_path / "camera.yaml")
    page.path.setText(str(path))
    assert page.isComplete() and "7246.4" in page.summary.text()
    assert page.validatePage() and panel.state.intrinsics is not None
    assert panel.state.intrinsics_source.startswith("OpenCV file")


def test_session_keeps_the_inputs_and_the_calibration_file(panel, qtbot, sim_bench, tmp_path):
    los = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 9), np.linspace(-0.07, 0.07, 7)), -1)
    los = los.reshape(-1, 2)
    model, _ = fit_error_model(los, 1.002 * los, 2)
    screen = screen_camera_for_bench(sim_bench)
    calibration = Calibration(screen, sim_bench.camera.intrinsics, model)
    path = calibration.save(tmp_path / "calibration.json")
    panel.load_calibration(path)
    panel.page("patterns").step.setValue(24.0)
    panel.page("fit").degree.setCurrentText("4")
    state = panel.session_state()
    assert state["step_px"] == 24.0 and state["degree"] == "4"
    assert state["calibration_file"] == str(path)

    other = CalibrationPanel(Workbench(sim_bench, "sim", 1))
    qtbot.addWidget(other)
    other.restore_session({**state, "copies": "many", "unknown": 1})
    assert other.page("patterns").step.value() == 24.0
    assert other.page("fit").degree.currentText() == "4"
    assert other.page("patterns").copies.value() == 1  # a wrong type is ignored
    assert other.workbench.calibration is not None
    assert other.workbench.calibration_label == "calibration.json"
    panel.load_calibration(tmp_path / "missing.json")
    assert "does not exist" in panel.banner.label.text()


def test_restored_pattern_inputs_without_a_bench_wait_for_one(qtbot):
    bare = CalibrationPanel(Workbench(None, "sim", 1))
    qtbot.addWidget(bare)
    bare.restore_session({"step_px": 24.0, "split": 3, "copies": 2})
    patterns = bare.page("patterns")
    qtbot.wait(400)  # past the layout's debounce: nothing runs, nothing raises
    assert patterns.step.value() == 24.0 and not patterns.refresh_later.isActive()
    assert not bare.wizard.isEnabled() and "Connect" in bare.no_bench.text()


def test_a_session_of_other_patterns_is_refused_with_the_fix(panel, qtbot, tmp_path):
    session = tmp_path / "other"
    session.mkdir()
    manifest = {"format_version": 1, "jobs": {"x": "0"}, "settings": {"exposure_us": 8000.0}}
    (session / "session.json").write_text(json.dumps(manifest))
    (session / "x.npz").write_bytes(b"a capture of pattern x")  # without one: a new session
    go_to_acquisition(panel, qtbot, session, split=2)
    acquisition = panel.page("acquisition")
    acquisition.start_button.click()
    qtbot.waitUntil(lambda: not acquisition.running, timeout=30000)
    assert "different acquisition" in acquisition.message.text()
    assert "new session directory" in acquisition.message.text()
    assert not acquisition.isComplete() and acquisition.start_button.isEnabled()
