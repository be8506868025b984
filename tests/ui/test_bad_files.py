"""Bad files opened from the GUI (File ▸ Open session, Load calibration file): each is one
readable message naming the file and the key, and nothing changes."""

import json
import math

import numpy as np
import pytest
from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QFileDialog, QMessageBox

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.ui.main_window import MainWindow


@pytest.fixture
def window(qtbot, tmp_path, sim_bench):
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(bench=sim_bench, settings=settings)
    qtbot.addWidget(window)
    yield window
    window.shutdown()


def menu_action(window, menu_title, text):
    menu = next(a.menu() for a in window.menuBar().actions() if a.text() == menu_title)
    return next(a for a in menu.actions() if a.text() == text)


def message_box_text(window, qtbot) -> str:
    def boxes():
        return [b for b in window.findChildren(QMessageBox) if b.isVisible()]

    qtbot.waitUntil(lambda: len(boxes()) == 1, timeout=10000)
    box = boxes()[0]
    text = box.text()
    box.close()
    return text


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"\xff\xfe{\x00}\x00", "not UTF-8 text (byte 0 is 0xff)"),
        (b"[" * 10_000, "nested deeper than 32 levels, unlike any session file"),
        ("seed", "'bench.seed': must be int/NoneType, got str 'x'"),
        ("grid", "'panels.feasibility.grid_size': must be a number, got a string 'many'"),
    ],
)
def test_file_open_session_shows_one_readable_message(
    window, qtbot, tmp_path, monkeypatch, content, expected
):
    path = tmp_path / "bad-session.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        window.save_session(path)
        document = json.loads(path.read_text())
        if content == "seed":
            document["bench"]["seed"] = "x"
        else:
            document["panels"]["feasibility"]["grid_size"] = "many"
        path.write_text(json.dumps(document))
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *args: (str(path), ""))
    grid = window.panels["feasibility"].grid_size.value()
    menu_action(window, "&File", "&Open session…").trigger()
    text = message_box_text(window, qtbot)
    assert text.startswith(f"{path}: ") and expected in text, text
    assert "Traceback" not in text and "\n" not in text
    assert window.panels["feasibility"].grid_size.value() == grid


def calibration_document(bench) -> dict:
    los = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 9), np.linspace(-0.07, 0.07, 7)), -1)
    los = los.reshape(-1, 2)
    model, _ = fit_error_model(los, 1.002 * los, 2)
    return Calibration(screen_camera_for_bench(bench), bench.camera.intrinsics, model).to_dict()


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (
            lambda d: d["camera"]["camera_matrix"][0].__setitem__(0, math.nan),
            "'camera.camera_matrix' holds NaN or infinite values, expected finite numbers",
        ),
        (
            lambda d: d["screen"].__setitem__("focal_px", 1e-9),
            "'screen.focal_px': |focal| must be in 1..1e+08 px (got 1e-09); recalibrate",
        ),
        (
            lambda d: d["model"]["forward"].__setitem__("degree", 99),
            "'model.forward.degree': must be one of 1..7 (got 99); recalibrate",
        ),
    ],
)
def test_load_calibration_shows_one_readable_message(
    window, qtbot, tmp_path, monkeypatch, sim_bench, edit, expected
):
    document = calibration_document(sim_bench)
    edit(document)
    path = tmp_path / "bad-calibration.json"
    path.write_text(json.dumps(document))
    panel = window.show_panel("calibration")
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *args: (str(path), ""))
    panel.choose_calibration()
    assert f"{path}: {expected}" in panel.banner.text, panel.banner.text
    assert "Traceback" not in panel.banner.text
    assert panel.calibration_path is None and window.workbench.calibration is None
