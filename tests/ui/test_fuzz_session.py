"""Mutation fuzz of GUI session files: every mutant is refused naming the file, or opens in the
main window with sane values."""

import json
import tempfile
from functools import cache
from pathlib import Path

import pytest
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.ui.session import Session, load_session, save_session

EXAMPLES = 300
NAME = "session.json"
_SETTINGS = tempfile.mkdtemp(prefix="retina-fuzz-session-")


@cache
def window():
    """One bare main window (no bench) for every mutant."""
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from retina_gui.ui.main_window import MainWindow

    QApplication.instance() or QApplication([])
    settings = QSettings(str(Path(_SETTINGS) / "settings.ini"), QSettings.Format.IniFormat)
    return MainWindow(bench=None, settings=settings)


@cache
def valid() -> dict:
    """The session of the bare window, with a seed and lens files as users save them."""
    session = window().session()
    session.seed = 7
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / NAME
        save_session(path, session)
        return json.loads(path.read_text())


MUTANTS = st.deferred(
    lambda: st.one_of(
        text_mutants(json.dumps(valid(), indent=2).encode()),
        tree_mutants(valid(), lambda tree: json.dumps(tree).encode()),
    )
)


def read(path: Path) -> Session:
    """Open the session in the window (File > Open session), then read what it holds."""
    window().open_session(path)
    return load_session(path)


def use(session: Session) -> None:
    assert isinstance(session.profile, str) and session.profile
    assert session.seed is None or 0 <= session.seed < 2**32
    assert isinstance(session.current_panel, str)
    assert all(isinstance(state, dict) for state in session.panels.values())


@pytest.fixture(scope="module", autouse=True)
def shut_the_window(qapp):
    yield
    window().shutdown()


def test_a_saved_session_reads_back_identically(tmp_path):
    path = tmp_path / NAME
    path.write_text(json.dumps(valid()))
    session = read(path)
    assert session.seed == 7 and session.panels == valid()["panels"]
    use(session)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_session_file(data):
    assert_held(NAME, data, read, use)
