"""The application shell: panels registry, sessions, menus, status bar."""

import json
import sys
import time

import pytest
from PySide6.QtCore import Qt

from hardware.profile import load_bench
from retina_gui.core.errors import RetinaError
from retina_gui.ui.main_window import MainWindow
from retina_gui.ui.session import Session, load_session, save_session


@pytest.fixture
def bare_window(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(bench=None, settings=settings)
    qtbot.addWidget(window)
    yield window
    window.shutdown()


def test_window_without_bench_connects_nothing(bare_window):
    assert bare_window.workbench.bench is None
    assert bare_window.status.devices.text().startswith("no bench connected")


def test_unknown_or_missing_panel_says_it_is_not_available(bare_window):
    with pytest.raises(KeyError, match="not available"):
        bare_window.show_panel("no-such-panel")


def test_session_round_trip_and_recent_list(bare_window, tmp_path):
    path = tmp_path / "s.json"
    bare_window.save_session(path)
    document = json.loads(path.read_text())
    assert document["format_version"] == 1
    assert bare_window.recent_sessions() == [str(path)]
    bare_window.open_session(path)
    assert bare_window.recent_menu.actions()[0].text() == str(path)


def test_session_file_errors_name_the_problem(tmp_path):
    path = tmp_path / "s.json"
    save_session(path, Session(profile="sim", seed=3, panels={"feasibility": {"grid": 40}}))
    assert load_session(path).panels == {"feasibility": {"grid": 40}}
    document = json.loads(path.read_text())
    document["format_version"] = 99
    path.write_text(json.dumps(document))
    with pytest.raises(RetinaError, match="format_version 99"):
        load_session(path)
    path.write_text("{not json")
    with pytest.raises(RetinaError, match="not a session file"):
        load_session(path)


def test_one_line_window_on_the_simulated_bench(qtbot, sim_bench):
    window = MainWindow(bench=sim_bench)
    qtbot.addWidget(window)
    assert {"feasibility", "lenses", "live", "alignment"} <= set(window.panels)
    qtbot.waitUntil(lambda: "relay" in window.status.stages.text(), timeout=10000)
    relay = sim_bench.stages["relay"].position_mm
    assert f"relay {relay:.2f} mm" in window.status.stages.text()
    camera = sim_bench.stages["camera"].position_mm
    assert window.status.stages.text().endswith(f"camera {camera:.2f} mm  mount x +0.00 y +0.00 mm")
    assert window.status.temperature.text().endswith("°C")
    assert window.status.calibration.text() == "not calibrated"
    window.workbench.set_calibration("cal-1", timestamp=time.time() - 7200)
    assert window.status.calibration.text() == "calibration cal-1, 2.0 h ago"
    window.shutdown()


def test_bench_menu_connects_a_profile_in_a_worker(bare_window, qtbot):
    with qtbot.waitSignal(bare_window.workbench.bench_changed, timeout=20000):
        bare_window.connect_bench("sim", seed=3)
    assert bare_window.workbench.bench is not None and bare_window.workbench.seed == 3
    live = bare_window.panels["live"]
    assert live.live_button.isEnabled()


def test_screenshot_renders_a_populated_panel(tmp_path, monkeypatch):
    from PySide6.QtGui import QImage

    from retina_gui.ui.app import SCREENSHOT_SIZE, main

    monkeypatch.setattr(sys, "excepthook", sys.excepthook)  # main() installs its own
    path = tmp_path / "feasibility.png"
    assert main(["--screenshot", str(path), "--panel", "feasibility", "--seed", "1"]) == 0
    image = QImage(str(path))
    assert (image.width(), image.height()) == SCREENSHOT_SIZE


def test_screenshot_of_a_missing_panel_says_it_is_not_available(tmp_path, monkeypatch, capsys):
    from retina_gui.ui import app, panels

    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    monkeypatch.setitem(panels.PANEL_MODULES, "future", "retina_gui.ui.future_panel")
    code = app.main(["--screenshot", str(tmp_path / "x.png"), "--panel", "future"])
    assert code == 2
    error = capsys.readouterr().err
    assert "panel 'future' is not available" in error and "not part of this build" in error
    assert not (tmp_path / "x.png").exists()


def test_uncaught_errors_are_logged_and_shown_readably(qtbot, monkeypatch, caplog):
    from PySide6.QtWidgets import QApplication, QMessageBox

    from retina_gui.ui.common.error_reporting import install_excepthook

    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    install_excepthook()
    try:
        raise ZeroDivisionError("division by zero in a slot")
    except ZeroDivisionError as error:
        sys.excepthook(type(error), error, error.__traceback__)
    assert "uncaught exception" in caplog.text and "ZeroDivisionError" in caplog.text

    def shown():
        boxes = [w for w in QApplication.topLevelWidgets() if isinstance(w, QMessageBox)]
        return [b for b in boxes if "division by zero in a slot" in b.text()]

    qtbot.waitUntil(lambda: bool(shown()), timeout=5000)
    box = shown()[0]
    assert box.text().startswith("Unexpected ZeroDivisionError: division by zero in a slot.")
    assert "Traceback" not in box.text()
    box.close()


def test_layout_and_last_session_are_restored_on_start(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    first = MainWindow(settings=settings)
    qtbot.addWidget(first)
    first.panels["feasibility"].inputs["min_gap_mm"].setValue(75)
    first.show_panel("lenses")
    first.save_layout()
    first.shutdown()
    second = MainWindow(settings=settings)
    qtbot.addWidget(second)
    second.restore_layout()
    assert second.panels["feasibility"].inputs["min_gap_mm"].value() == 75
    assert second.current_panel_name() == "lenses"
    assert settings.value("window/geometry") is not None
    second.shutdown()


def test_self_test_exercises_every_device_and_reconnects(qtbot, sim_bench):
    window = MainWindow(bench=sim_bench, profile="sim", seed=1)
    qtbot.addWidget(window)
    window.self_test()
    qtbot.waitUntil(lambda: hasattr(window, "self_test_box"), timeout=60000)
    text = window.self_test_box.text()
    assert window.self_test_box.windowTitle() == "Self-test passed"
    for device in ("display", "camera", "probe", "stage.relay"):
        assert f"{device} (sim): ok" in text
    qtbot.waitUntil(lambda: window.workbench.bench is not None, timeout=20000)
    assert window.workbench.bench is not sim_bench and window.workbench.seed == 1
    window.shutdown()


def test_a_design_picked_on_the_map_flows_to_lenses_and_alignment(qtbot, sim_bench):
    window = MainWindow(bench=sim_bench)
    qtbot.addWidget(window)
    feasibility = window.panels["feasibility"]
    qtbot.waitUntil(lambda: feasibility.map is not None, timeout=20000)
    feasibility.pick(70.0, 60.0)
    report = window.panels["lenses"].report
    assert float(report.relay.focal_mm) == pytest.approx(70.0)
    assert float(report.collimator.focal_mm) == pytest.approx(60.0)
    alignment = window.panels["alignment"]
    origin = sim_bench.settings["paraxial_targets_mm"]["screen"]
    assert alignment.targets_mm()["relay"] == pytest.approx(
        origin + report.stage_targets_mm["relay"]
    )
    window.shutdown()


def test_first_start_takes_most_of_the_screen(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    settings = QSettings(str(tmp_path / "fresh.ini"), QSettings.Format.IniFormat)
    window = MainWindow(settings=settings)
    qtbot.addWidget(window)
    window.restore_layout()
    available = window.screen().availableGeometry()
    assert window.width() == int(available.width() * 0.85)
    assert window.height() == int(available.height() * 0.85)
    window.shutdown()


def test_a_design_taken_from_the_map_can_be_undone_and_the_design_file_reloaded(qtbot):
    # the paraxial twin: its own design (thin lenses) differs from the design file's lenses
    bench = load_bench("sim-paraxial", seed=1)
    window = MainWindow(bench=bench)
    qtbot.addWidget(window)
    feasibility, lenses = window.panels["feasibility"], window.panels["lenses"]
    qtbot.waitUntil(lambda: feasibility.map is not None, timeout=20000)
    qtbot.waitUntil(lambda: lenses.catalog is not None, timeout=20000)
    lenses.select_design_file("retina-final")
    loaded = lenses.design
    assert float(lenses.report.relay.focal_mm) == pytest.approx(111.94, abs=0.01)
    assert feasibility.choose(70.0, 60.0)  # a click on the map changes nothing
    assert lenses.design == loaded and lenses.design_file.currentText() == "retina-final"
    feasibility.use_chosen()
    assert float(lenses.report.relay.focal_mm) == pytest.approx(70.0)
    assert lenses.design_file.currentText() == "—"  # the lists no longer show the file
    assert lenses.undo_button.isEnabled()
    lenses.undo_button.click()
    assert lenses.design == loaded and lenses.design_file.currentText() == "retina-final"
    lenses.undo_button.click()  # and further back: the bench's own design, before the file
    assert float(lenses.report.relay.focal_mm) == pytest.approx(82.8)
    assert lenses.design_file.currentText() == "—" and not lenses.undo_button.isEnabled()
    feasibility.use_chosen()
    lenses.design_file.textActivated.emit("retina-final")  # chosen again in the box: reloaded
    assert lenses.design == loaded and lenses.design_file.currentText() == "retina-final"
    window.shutdown()
    bench.close()


def test_the_status_line_cuts_what_does_not_fit_with_an_ellipsis(qtbot, sim_bench):
    window = MainWindow(bench=sim_bench)
    qtbot.addWidget(window)
    window.show()
    stages = window.status.stages
    qtbot.waitUntil(lambda: "mount" in stages.text(), timeout=10000)
    needed = stages.fontMetrics().horizontalAdvance(stages.text())
    window.resize(1900, 900)
    qtbot.waitUntil(lambda: stages.width() >= needed, timeout=5000)  # room: the whole text
    window.resize(900, 700)  # as narrow as the panels let it be (about 1200 px)
    qtbot.waitUntil(lambda: stages.width() < needed, timeout=5000)
    shown = stages.fontMetrics().elidedText(
        stages.text(), Qt.TextElideMode.ElideRight, stages.width()
    )
    assert shown.endswith("…") and stages.toolTip() == stages.text()
    window.shutdown()
