"""The GUI's calibration is bound to its bench: a restart opens the same simulated twin, a
calibration of another camera is refused by the panels until allowed, and its age is its own."""

import dataclasses
import time

import pytest
from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QCheckBox, QPushButton

from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.compensation.health import check_health
from retina_gui.ui.campaign.panel import CampaignPanel
from retina_gui.ui.compensation.panel import CompensationPanel
from retina_gui.ui.main_window import MainWindow
from retina_gui.ui.workbench import Workbench


def connected_window(qtbot, settings):
    """A window as `retina-gui` opens it: no seed on the command line."""
    window = MainWindow(settings=settings)
    qtbot.addWidget(window)
    with qtbot.waitSignal(window.workbench.bench_changed, timeout=20000):
        window.connect_bench("sim")
    return window


def test_a_restart_opens_the_same_twin_and_its_calibration_still_fits(
    qtbot, tmp_path, seed1_calibration
):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    first = connected_window(qtbot, settings)
    errors = truth.hidden_errors(first.workbench.bench)
    first.workbench.set_calibration("seed-1", calibration=seed1_calibration)
    campaign = first.panels["campaign"]
    assert first.workbench.seed == 1 and first.session().seed == 1
    assert "WARNING" not in campaign.calibration_label.text()
    with first.workbench.device_lock:
        before = check_health(first.workbench.bench, seed1_calibration)
    first.shutdown()

    second = connected_window(qtbot, settings)  # the restart
    try:
        assert truth.hidden_errors(second.workbench.bench) == errors
        second.workbench.set_calibration("seed-1", calibration=seed1_calibration)
        assert "WARNING" not in second.panels["campaign"].calibration_label.text()
        with second.workbench.device_lock:
            after = check_health(second.workbench.bench, seed1_calibration)
    finally:
        second.shutdown()
    assert before.ok and after.ok
    assert abs(after.p99_arcsec - before.p99_arcsec) <= 0.1 * before.p99_arcsec


def test_a_calibration_of_another_camera_is_refused_until_allowed(qtbot, seed1_calibration):
    bench = load_bench("sim-50mm")
    workbench = Workbench(bench, "sim-50mm")
    panels = [CampaignPanel(workbench), CompensationPanel(workbench)]
    try:
        for panel in panels:
            qtbot.addWidget(panel)
        workbench.set_calibration("seed-1 sim", calibration=seed1_calibration)
        campaign, compensation = panels
        for panel in panels:
            assert "REFUSED: the calibration was made on another bench" in (
                panel.calibration_label.text()
            )
        assert not campaign.start_button.isEnabled()
        assert not compensation.run_button.isEnabled()

        allow = campaign.findChild(QCheckBox)
        allow.setChecked(True)
        assert workbench.allow_other_bench
        assert compensation.findChild(QCheckBox).isChecked()  # one choice for the workbench
        for panel in panels:
            assert "WARNING: the calibration was taken on another bench" in (
                panel.calibration_label.text()
            )
        assert campaign.start_button.isEnabled() and compensation.run_button.isEnabled()
    finally:
        for panel in panels:
            panel.shutdown()
        bench.close()


def test_the_status_bar_shows_the_calibrations_own_age(qtbot, sim_bench, seed1_calibration):
    window = MainWindow(bench=sim_bench, profile="sim", seed=1)
    qtbot.addWidget(window)
    three_hours_ago = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - 3 * 3600))
    old = dataclasses.replace(
        seed1_calibration, metadata={**seed1_calibration.metadata, "time_utc": three_hours_ago}
    )
    try:
        window.workbench.set_calibration("old.json", calibration=old)
        assert window.status.calibration.text() == "calibration old.json, 3.0 h ago"
    finally:
        window.shutdown()


def test_the_calibration_group_checks_the_calibration_on_the_bench(
    qtbot, sim_bench, seed1_calibration
):
    workbench = Workbench(sim_bench, "sim", 1)
    panel = CampaignPanel(workbench)
    qtbot.addWidget(panel)
    try:
        check = next(b for b in panel.findChildren(QPushButton) if b.text() == "Check on the bench")
        check.click()  # nothing loaded yet: said, not run
        assert "Load a calibration" in panel.banner.text and not panel.tasks.is_busy()
        panel.banner.clear()
        workbench.set_calibration("seed-1", calibration=seed1_calibration)
        check.click()
        qtbot.waitUntil(lambda: "health check" in panel.calibration_label.text(), timeout=30000)
        text = panel.calibration_label.text()
        assert "Calibration health check passed" in text and "against a limit of" in text
        assert panel.banner.text == ""
    finally:
        panel.shutdown()


def test_a_self_test_keeps_the_lens_lists_and_the_twin(qtbot, tmp_path):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = connected_window(qtbot, settings)
    try:
        lenses = window.panels["lenses"]
        qtbot.waitUntil(lambda: lenses.catalog is not None, timeout=20000)
        lenses.select_design_file("retina-final")
        loaded, errors = lenses.design, truth.hidden_errors(window.workbench.bench)
        relay = window.workbench.bench.stages["relay"]
        relay.move_to(relay.position_mm + 1.25)  # the operator's stage, moved before the test
        relay.wait()
        moved = relay.position_mm
        window.self_test()
        qtbot.waitUntil(lambda: hasattr(window, "self_test_box"), timeout=60000)
        qtbot.waitUntil(lambda: window.workbench.bench is not None, timeout=20000)
        assert lenses.design == loaded and lenses.design_file.currentText() == "retina-final"
        assert truth.hidden_errors(window.workbench.bench) == errors
        qtbot.waitUntil(lambda: not window.tasks.is_busy(), timeout=20000)
        assert window.workbench.bench.stages["relay"].position_mm == pytest.approx(moved)
    finally:
        window.shutdown()
