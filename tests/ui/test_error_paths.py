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
