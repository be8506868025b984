"""The compensation preview on the simulated bench: star fields, the Moon limb, images."""

import cv2
import numpy as np
import pytest

from hardware.sim import truth
from retina_gui.ui.compensation.panel import CompensationPanel
from retina_gui.ui.workbench import Workbench

SUBPIXEL_P99_ARCSEC = 8.0  # paper section 5.3: 99 % below 8 arcsec


@pytest.fixture
def calibration(seed1_calibration):
    return seed1_calibration


@pytest.fixture
def panel(shown_panel):
    return shown_panel(CompensationPanel)


def run(panel, qtbot):
    panel.result = None
    panel.run_button.click()
    qtbot.waitUntil(lambda: panel.result is not None, timeout=60000)
    return panel.result.shown


def test_no_calibration_is_said_and_blocks_the_run(panel):
    assert not panel.run_button.isEnabled()
    assert "No calibration is loaded" in panel.calibration_label.text()


def test_subpixel_star_field_beats_pixelic(panel, qtbot, calibration, heartbeat):
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    assert panel.run_button.isEnabled()
    heartbeat.start()
    panel.mode.setCurrentIndex(0)  # sub-pixel
    result = run(panel, qtbot)
    subpixel = panel.last_statistics
    assert result.mode == "subpixel"
    # the faintest stars on the traced lenses' vignetted, 3-5 px wide corner spots are missed
    # (263 of 295 found on seed 1)
    assert subpixel["stars"] >= 0.9 * 300 and subpixel["matched"] >= 0.85 * subpixel["stars"]
    # the paper's 8 arcsec on a fresh seed-1 bench (5.9): exposed for the faint stars on the
    # wide edge spots, the brightest 2 % may clip (exposed so that none clips: 9.8)
    assert subpixel["error_arcsec"]["p99"] < SUBPIXEL_P99_ARCSEC
    assert f"p99 {subpixel['error_arcsec']['p99']:.2f}″" in panel.statistics.text()
    assert panel.heat_image.image is not None and panel.heat_image.image.max() > 0

    panel.mode.setCurrentIndex(1)  # pixelic
    assert run(panel, qtbot).mode == "pixelic"
    pixelic = panel.last_statistics
    heartbeat.assert_no_stall()
    screen_ifov = calibration.statistics["screen_ifov_arcsec"]
    # one lit pixel per star: errors spread over the screen pixel (section 5.2), not below it
    assert subpixel["error_arcsec"]["p99"] < pixelic["error_arcsec"]["p99"] <= screen_ifov
    assert pixelic["error_arcsec"]["p50"] > 3 * subpixel["error_arcsec"]["p50"]


def test_defocused_stars_are_compensated_too(panel, qtbot, calibration):
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    panel.n_stars.setValue(120)
    panel.psf_sigma.setValue(1.5)
    result = run(panel, qtbot)
    stats = panel.last_statistics
    assert result.mode == "subpixel" and result.intended.max() < 0.1  # spread, not points
    assert stats["matched"] >= 0.97 * stats["stars"]
    assert stats["error_arcsec"]["p99"] < SUBPIXEL_P99_ARCSEC
    assert panel.camera_view.marker_counts["matched stars"] == stats["matched"]
    panel.scene.setCurrentText("Moon")
    run(panel, qtbot)
    assert "matched stars" not in panel.camera_view.overlays  # no stale markers, no legend


@pytest.mark.parametrize("phase_deg", [0.0, 60.0])
def test_moon_limb_lands_on_its_truth_ellipse(panel, qtbot, calibration, phase_deg):
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    panel.scene.setCurrentText("Moon")
    panel.phase.setValue(phase_deg)
    result = run(panel, qtbot)
    stats = panel.last_statistics
    assert result.scene == "Moon" and stats["limb_points"] > 150
    ifov = calibration.statistics
    camera_px_per_screen_px = ifov["screen_ifov_arcsec"] / ifov["camera_ifov_arcsec"]
    # pixelic compensation of a resolved target: the limb within a fraction of a screen pixel;
    # the edges corrected for the blur that spreads a gibbous Moon's bright rim outwards (seed 1,
    # phases 0-90: mean offsets within +-0.07 camera px, p95 0.51-0.65, from +0.24-0.32 at 30-90
    # degrees before the correction)
    # the blur the edge fit finds is the twin's spot there: the traced lenses' along the limb
    bench = panel.workbench.bench
    limb = truth.camera_to_screen(bench, panel.result.shown.errors.limb_px)
    spot = float(np.median(truth.spot_sigma_px(bench, limb)))
    assert stats["edge_blur_sigma_px"] == pytest.approx(spot, rel=0.35)
    assert abs(stats["mean_offset_px"]) < 0.15
    assert stats["abs_offset_px"]["p95"] < 0.6 * camera_px_per_screen_px
    assert np.hypot(*stats["centre_shift_px"]) < 0.4 * camera_px_per_screen_px
    assert "Moon limb" in panel.statistics.text()
    assert panel.camera_view.marker_counts["limb edge points"] == stats["limb_points"]


def test_image_files_are_compensated_or_refused_with_the_size(panel, qtbot, calibration, tmp_path):
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    image = np.zeros((1200, 1920), np.uint8)
    cv2.circle(image, (960, 600), 150, 200, -1)
    good = tmp_path / "disc.png"
    cv2.imwrite(str(good), image)
    panel.scene.setCurrentText("image file")
    panel.image_path.setText(str(good))
    result = run(panel, qtbot)
    assert result.errors is None and result.display.max() > 0.7
    assert not np.array_equal(result.display > 0.4, result.intended > 0.4)  # remapped
    wrong = tmp_path / "small.png"
    cv2.imwrite(str(wrong), image[:600, :800])
    panel.image_path.setText(str(wrong))
    panel.run_button.click()
    qtbot.waitUntil(lambda: "800x600" in panel.banner.label.text(), timeout=30000)
    assert "display's resolution" in panel.banner.label.text()


def test_session_keeps_the_scene(panel, qtbot, sim_bench):
    panel.scene.setCurrentText("Moon")
    panel.phase.setValue(45.0)
    panel.n_stars.setValue(120)
    state = panel.session_state()
    other = CompensationPanel(Workbench(sim_bench, "sim", 1))
    qtbot.addWidget(other)
    other.restore_session(state)
    assert other.scene.currentText() == "Moon" and other.phase.value() == 45.0
    assert other.n_stars.value() == 120 and other.parameters.currentIndex() == 1


def test_no_result_outlives_the_state_it_was_measured_in(panel, qtbot, calibration, tmp_path):
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    panel.scene.setCurrentText("Moon")
    run(panel, qtbot)
    assert "intended limb" in panel.camera_view.overlays
    panel.scene.setCurrentText("star field")  # a setting changed: the Moon result is stale
    assert panel.statistics.text().startswith("STALE: the scene settings changed")
    panel.n_stars.setValue(80)
    result = run(panel, qtbot)  # a new scene: no limb legend, no stale mark, a y-down heat map
    assert set(panel.camera_view.overlays) == {"matched stars"}
    legend = [label.text for _, label in panel.camera_view.legend.items]
    assert legend == ["matched stars"]
    assert not panel.statistics.text().startswith("STALE") and result.scene == "star field"
    assert panel.heat.getPlotItem().getViewBox().yInverted()

    panel.scene.setCurrentText("image file")  # a failing run: banner, and nothing old shown
    panel.image_path.setText(str(tmp_path / "missing.png"))
    panel.run_button.click()
    qtbot.waitUntil(lambda: panel.banner.text != "", timeout=30000)
    assert panel.result is None and panel.camera_view.image.image is None
    assert panel.camera_view.overlays == {} and "last run failed" in panel.statistics.text()
    panel.scene.setCurrentText("star field")  # the next good run clears the old message
    run(panel, qtbot)
    assert panel.banner.text == ""
