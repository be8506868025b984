"""No panel action blocks the event loop: a 10 ms heartbeat never stalls for 200 ms (the
`heartbeat` fixture of conftest discounts the GUI thread's wait for a CPU, against a baseline)."""

import pytest

from retina_gui.ui.main_window import MainWindow


@pytest.fixture
def window(qtbot, sim_bench):
    window = MainWindow(bench=sim_bench)
    qtbot.addWidget(window)
    window.resize(1400, 900)
    window.show()
    qtbot.waitExposed(window)
    yield window
    window.shutdown()


def idle(window):
    runners = [panel.tasks for panel in window.panels.values()]
    return not any(runner.is_busy() for runner in runners)


def test_panel_actions_never_stall_the_event_loop(window, qtbot, heartbeat):
    qtbot.waitUntil(lambda: idle(window), timeout=20000)  # start-up work (catalogue, map)
    heartbeat.start()
    feasibility = window.show_panel("feasibility")
    feasibility.grid_size.setValue(200)
    feasibility.recompute()
    qtbot.waitUntil(lambda: idle(window), timeout=20000)
    feasibility.pick(82.8, 86.8)
    lenses = window.show_panel("lenses")
    lenses.relay_table.item(0, 1).setText("85")
    live = window.show_panel("live")
    live.choose_pattern("dots")
    live.live_button.click()
    qtbot.waitUntil(lambda: live.frames_shown >= 5, timeout=20000)
    live.live_button.click()
    live.run_auto_exposure()
    qtbot.waitUntil(lambda: idle(window), timeout=20000)
    alignment = window.show_panel("alignment")
    alignment.move_stage("relay", alignment.targets_mm()["relay"] + 1.0)
    alignment.measure()
    qtbot.waitUntil(lambda: alignment.measurement is not None and idle(window), timeout=20000)
    heartbeat.assert_no_stall()
