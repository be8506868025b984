"""The Qt display draws frames 1:1 on the chosen screen and refuses a screen of the wrong size."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from hardware.base import DeviceNotFoundError
from hardware.drivers.qt_display import QtDisplay


@pytest.fixture
def screen_size(qapp):
    from PySide6.QtGui import QGuiApplication

    screen = QGuiApplication.primaryScreen()
    ratio = screen.devicePixelRatio()
    return round(screen.geometry().width() * ratio), round(screen.geometry().height() * ratio)


def test_refuses_a_screen_whose_size_is_not_the_displays(screen_size):
    with pytest.raises(DeviceNotFoundError, match=r"refusing to show a scaled image"):
        QtDisplay("oled", 0, screen_size[0] + 1, screen_size[1], 0.0096, 8, 2.2)
    with pytest.raises(DeviceNotFoundError, match=r"no screen 3 \(screens: 0"):
        QtDisplay("oled", 3, *screen_size, 0.0096, 8, 2.2)
    with pytest.raises(DeviceNotFoundError, match="no screen 'HDMI-9'"):
        QtDisplay("oled", "HDMI-9", *screen_size, 0.0096, 8, 2.2)


def test_draws_every_pixel_one_to_one(qapp, screen_size):
    width, height = screen_size
    display = QtDisplay("oled", 0, width, height, 0.0096, 8, 2.2)
    frame = np.random.default_rng(5).integers(0, 256, (height, width), dtype=np.uint8)
    display.show(frame)
    qapp.processEvents()
    assert np.array_equal(display.rendered(), frame)
    display.close()


def test_draws_one_to_one_on_a_hidpi_screen():
    """With a device-pixel ratio of 2 the window still maps one frame pixel to one device pixel."""
    code = (
        "import numpy as np\n"
        "from PySide6 import QtWidgets\n"
        "app = QtWidgets.QApplication([])\n"
        "from hardware.drivers.qt_display import QtDisplay\n"
        "s = app.primaryScreen(); r = s.devicePixelRatio(); g = s.geometry()\n"
        "w, h = round(g.width() * r), round(g.height() * r)\n"
        "d = QtDisplay('oled', 0, w, h, 0.0096, 8, 2.2)\n"
        "f = np.random.default_rng(0).integers(0, 256, (h, w), dtype=np.uint8)\n"
        "d.show(f); app.processEvents()\n"
        "print(r, np.array_equal(d.rendered(), f))\n"
    )
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "QT_SCALE_FACTOR": "2"}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert result.stdout.split() == ["2.0", "True"], result.stderr


def test_frames_shown_from_a_worker_thread_are_drawn_by_the_gui_thread(qapp, qtbot, screen_size):
    import threading

    width, height = screen_size
    display = QtDisplay("oled", 0, width, height, 0.0096, 8, 2.2)
    frame = np.full((height, width), 77, np.uint8)
    worker = threading.Thread(target=display.show, args=(frame,))
    worker.start()
    worker.join(5.0)
    qtbot.waitUntil(lambda: display.rendered()[0, 0] == 77, timeout=2000)
    assert np.array_equal(display.rendered(), frame)
    display.close()


def test_records_when_each_frame_was_drawn(qapp, screen_size):
    width, height = screen_size
    display = QtDisplay("oled", 0, width, height, 0.0096, 8, 2.2)
    qapp.processEvents()
    assert display.swapped_frame == display.frame_counter == 1  # the black frame it opened with
    before = time.time()
    display.show(np.full((height, width), 7, np.uint8))
    assert display.swapped_frame == 1 and display.last_swap_time < before  # queued, not drawn
    qapp.processEvents()
    assert display.swapped_frame == display.frame_counter == 2
    assert before <= display.last_swap_time <= time.time()
    drawn = display.last_swap_time
    display.rendered()  # reading the window back draws it again, but no new frame
    assert display.swapped_frame == 2 and display.last_swap_time == drawn
    display.close()
