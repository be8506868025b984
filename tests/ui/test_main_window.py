"""The application shell: panels registry, sessions, menus, status bar."""

import json

import pytest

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
