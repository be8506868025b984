"""A user's pass over the workbench's error paths on the simulated bench: lost devices, soft
limits, manual stages, malformed files. Each error is a readable message with the fix, the bench
stays usable and nothing is lost."""

import pytest
from PySide6.QtCore import QSettings

from retina_gui.ui.main_window import MainWindow


@pytest.fixture
def window(qtbot, tmp_path, sim_bench):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(bench=sim_bench, settings=settings)
    qtbot.addWidget(window)
    yield window
    window.shutdown()


def test_camera_lost_mid_stream_stops_live_view_with_the_fix_and_restarts(window, qtbot):
    panel = window.show_panel("live")
    camera = window.workbench.bench.camera
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.frames_shown >= 2, timeout=10000)
    camera.disconnect()
    qtbot.waitUntil(lambda: panel.banner.text != "", timeout=10000)
    assert "Live view stopped" in panel.banner.text
    assert "not responding" in panel.banner.text and "Start live again" in panel.banner.text
    assert "Traceback" not in panel.banner.text
    assert not panel.timer.isActive() and not panel.live_button.isChecked()
    assert panel.live_button.text() == "Start live"
    camera.reconnect()
    shown = panel.frames_shown
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.frames_shown >= shown + 2, timeout=10000)
    assert camera.is_streaming
    panel.live_button.click()
    qtbot.waitUntil(lambda: not camera.is_streaming, timeout=5000)


def menu_action(window, menu_title, text):
    menu = next(a.menu() for a in window.menuBar().actions() if a.text() == menu_title)
    return next(a for a in menu.actions() if a.text() == text)


def test_after_a_lost_camera_bench_connect_brings_live_view_back(window, qtbot):
    panel = window.show_panel("live")
    old = window.workbench.bench
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.frames_shown >= 1, timeout=10000)
    old.camera.disconnect()
    qtbot.waitUntil(lambda: "Bench ▸ Connect" in panel.banner.text, timeout=10000)
    menu_action(window, "&Bench", "&Connect").trigger()
    qtbot.waitUntil(lambda: window.workbench.bench is not old, timeout=10000)
    shown = panel.frames_shown
    panel.live_button.click()
    qtbot.waitUntil(lambda: panel.frames_shown >= shown + 2, timeout=10000)
    assert window.workbench.bench.camera.is_streaming
    panel.live_button.click()
    qtbot.waitUntil(lambda: not window.workbench.bench.camera.is_streaming, timeout=5000)


def stage_positions(bench):
    return {name: stage.position_mm for name, stage in bench.stages.items()}


def test_a_target_past_a_soft_limit_names_stage_limit_and_fix_and_moves_nothing(window, qtbot):
    panel = window.show_panel("alignment")
    bench = window.workbench.bench
    qtbot.waitUntil(lambda: set(panel.positions) == set(bench.stages), timeout=5000)
    before = stage_positions(bench)
    low, high = bench.stages["collimator"].limits_mm
    panel.origin.setValue(panel.origin.value() + (high - low) + 50.0)  # every target past its end
    panel.move_all.click()
    text = panel.banner.text
    assert text.startswith("No stage moved: ")
    assert f"stage 'collimator' target {panel.targets_mm()['collimator']:.2f} mm" in text
    assert f"soft limits [{low:g}, {high:g}] mm" in text
    assert "Change the screen stage origin" in text
    assert stage_positions(bench) == before

    panel.banner.hide()
    panel.move_to_target("relay")  # one stage from its row's button: the driver's own check
    qtbot.waitUntil(lambda: panel.banner.text != "", timeout=5000)
    low, high = bench.stages["relay"].limits_mm
    assert "move relay: stage 'relay'" in panel.banner.text
    assert f"outside its soft limits [{low:g}, {high:g}] mm; nothing moved" in panel.banner.text
    assert "Choose a target inside them" in panel.banner.text
    assert stage_positions(bench) == before


def test_a_camera_lost_during_continuous_alignment_stops_measuring_with_the_fix(window, qtbot):
    panel = window.show_panel("alignment")
    camera = window.workbench.bench.camera
    panel.auto_exposure.setChecked(False)
    camera.disconnect()
    panel.continuous.setChecked(True)
    qtbot.waitUntil(lambda: panel.banner.text != "", timeout=10000)
    assert panel.banner.text.startswith("alignment measurement: camera")
    assert "reconnect it and retry" in panel.banner.text
    assert "Continuous measuring stopped" in panel.banner.text
    assert not panel.continuous.isChecked() and not panel.repeat.isActive()
    camera.reconnect()
    before = panel.measurement
    panel.measure()
    qtbot.waitUntil(lambda: panel.measurement is not before, timeout=20000)


@pytest.fixture
def manual_relay_window(qtbot, tmp_path):
    from hardware.config import resource_file

    text = resource_file("benches", "sim").read_text()
    sim_relay = '[stages.relay]\ndriver = "sim"'
    assert sim_relay in text
    profile = tmp_path / "manual-relay.toml"
    profile.write_text(text.replace(sim_relay, '[stages.relay]\ndriver = "manual"'))
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(bench=None, seed=1, settings=settings)
    qtbot.addWidget(window)
    window.connect_bench(str(profile))
    qtbot.waitUntil(lambda: window.workbench.bench is not None, timeout=10000)
    yield window
    window.shutdown()


def open_prompt(window, qtbot):
    from retina_gui.ui.common.operator_prompt import StagePromptDialog

    def visible():
        return [d for d in window.findChildren(StagePromptDialog) if d.isVisible()]

    qtbot.waitUntil(lambda: len(visible()) == 1, timeout=10000)
    return visible()[0]


@pytest.mark.parametrize("answer", ["confirm", "cancel"])
def test_move_all_asks_the_operator_for_a_manual_stage(manual_relay_window, qtbot, answer):
    window = manual_relay_window
    panel = window.show_panel("alignment")
    bench = window.workbench.bench
    assert bench.stages["relay"].kind == "manual"
    qtbot.waitUntil(lambda: set(panel.positions) == set(bench.stages), timeout=5000)
    relay_before = bench.stages["relay"].position_mm
    panel.origin.setValue(panel.origin.value() + 1.0)  # every target 1 mm further
    target = panel.targets_mm()["relay"]
    panel.move_all.click()
    dialog = open_prompt(window, qtbot)
    assert "relay" in dialog.windowTitle() and f"{target:.2f} mm" in dialog.label.text()
    if answer == "confirm":
        dialog.position.setValue(round(target, 1))
        dialog.accept()
    else:
        dialog.reject()
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=10000)
    others = [name for name in panel.targets_mm() if name != "relay"]
    for name in others:  # the motorised stages went to their targets either way
        assert bench.stages[name].position_mm == pytest.approx(panel.targets_mm()[name], abs=1e-3)
    if answer == "confirm":
        assert bench.stages["relay"].position_mm == pytest.approx(round(target, 1))
        assert panel.banner.text == ""
    else:
        assert bench.stages["relay"].position_mm == relay_before
        assert (
            f"move relay: stage 'relay': the operator cancelled the move; it stays at "
            f"{relay_before:.2f} mm" in panel.banner.text
        )


def test_closing_the_window_answers_an_open_prompt_so_nothing_hangs(manual_relay_window, qtbot):
    window = manual_relay_window
    panel = window.show_panel("alignment")
    bench = window.workbench.bench
    relay_before = bench.stages["relay"].position_mm
    panel.origin.setValue(panel.origin.value() + 1.0)
    panel.move_to_target("relay")
    dialog = open_prompt(window, qtbot)
    window.shutdown()  # the worker waiting for the operator is released by a Cancel
    assert not dialog.isVisible() and not window.operator_prompt.open_dialogs
    assert panel.tasks.pool.activeThreadCount() == 0
    assert bench.stages["relay"].position_mm == relay_before


def visible_message(window, qtbot):
    from PySide6.QtWidgets import QMessageBox

    def boxes():
        return [b for b in window.findChildren(QMessageBox) if b.isVisible()]

    qtbot.waitUntil(lambda: len(boxes()) == 1, timeout=10000)
    box = boxes()[0]
    text = box.text()
    box.close()
    return box.windowTitle(), text


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (("bit_depth = 8", "bit_depth = 8\nbit_dept = 9"), "[display] unknown key(s) bit_dept"),
        (
            ("pixel_pitch_mm = 0.0096", "pixel_pitch_mm = -1"),
            "[display] pixel_pitch_mm: must be > 0 (got -1.0); correct the value",
        ),
    ],
)
def test_a_malformed_profile_chosen_from_the_menu_is_named_and_the_bench_stays(
    window, qtbot, tmp_path, monkeypatch, edit, expected
):
    from PySide6.QtWidgets import QFileDialog, QInputDialog

    from hardware.config import resource_file
    from retina_gui.ui.main_window import PROFILE_FILE

    profile = tmp_path / "broken.toml"
    profile.write_text(resource_file("benches", "sim").read_text().replace(*edit))
    offered = []

    def pick_file_entry(parent, title, label, items, current, editable):
        offered.extend(items)
        return PROFILE_FILE, True

    monkeypatch.setattr(QInputDialog, "getItem", pick_file_entry)
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *args: (str(profile), ""))
    bench = window.workbench.bench
    window.choose_profile()
    title, text = visible_message(window, qtbot)
    assert "sim" in offered and offered[-1] == PROFILE_FILE
    assert title == f"connect {profile}"
    assert text.startswith(f"{profile}: {expected}") and "Traceback" not in text
    assert window.workbench.bench is bench and window.workbench.profile == "sim"
    assert bench.camera.grab().data.shape == (bench.camera.height, bench.camera.width)


def saved_patterns(session):
    return sum(1 for p in session.glob("*.npz") if not p.name.endswith(".frame.npz"))


def test_camera_lost_mid_acquisition_keeps_the_frames_and_resumes_the_rest(window, qtbot, tmp_path):
    window.resize(1300, 850)
    window.show()
    qtbot.waitExposed(window)
    panel = window.show_panel("calibration")
    wizard, camera, session = panel.wizard, window.workbench.bench.camera, tmp_path / "session"
    wizard.next()  # start page: a new calibration
    qtbot.waitUntil(panel.page("intrinsics").isComplete)
    wizard.next()
    patterns = panel.page("patterns")
    patterns.split.setValue(3)
    qtbot.waitUntil(lambda: patterns.counts.text().startswith("9 patterns"))
    wizard.next()
    acquisition = panel.page("acquisition")
    acquisition.session.setText(str(session))
    acquisition.start_button.click()
    qtbot.waitUntil(lambda: saved_patterns(session) >= 2, timeout=30000)
    camera.disconnect()
    qtbot.waitUntil(lambda: not acquisition.running, timeout=30000)
    kept = saved_patterns(session)
    assert 2 <= kept < 9 and not acquisition.isComplete()
    assert "not responding (disconnected); reconnect it and retry" in acquisition.message.text()
    assert acquisition.status.text().startswith("stopped: press Start to resume")
    assert acquisition.start_button.isEnabled()
    camera.reconnect()
    acquisition.start_button.click()
    qtbot.waitUntil(acquisition.isComplete, timeout=60000)
    assert panel.state.loaded_from_session == kept
    assert panel.state.acquired_this_run == 9 - kept
    assert saved_patterns(session) == 9


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("{not json", "calibration"),
        ('{"kind": "retina-calibration", "format_version": 99}', "format_version 99"),
        (None, "Check the path"),  # a directory where a file should be
    ],
)
def test_a_malformed_calibration_file_is_reported_readably(window, tmp_path, content, expected):
    panel = window.show_panel("calibration")
    path = tmp_path / "calib.json"
    if content is None:
        path.mkdir()
    else:
        path.write_text(content)
    panel.load_calibration(path)
    assert expected in panel.banner.text and "Traceback" not in panel.banner.text
    assert panel.calibration_path is None and window.workbench.calibration is None


def test_a_malformed_camera_intrinsics_file_is_reported_on_its_page(window, tmp_path):
    panel = window.show_panel("calibration")
    page = panel.page("intrinsics")
    path = tmp_path / "camera.yaml"
    path.write_text("%YAML:1.0\n---\ncamera_matrix: [1, 2\n")
    page.opencv.setChecked(True)
    page.path.setText(str(path))
    assert page.message.text() == (
        f"{path} is not an OpenCV FileStorage file (YAML, XML or JSON): its syntax is broken; "
        "export it again from the camera calibration"
    )
    assert not page.isComplete() and not page.validatePage()
