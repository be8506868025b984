"""The GUI thread never calls a device: every device call of every panel action runs in a worker.

Each device of the simulated bench is wrapped so that its blocking methods record the calling
thread; driving the panels must leave the GUI thread's record empty.
"""

import threading

import pytest

from hardware.base import Bench
from retina_gui.ui.main_window import MainWindow

BLOCKING = {
    "grab",
    "set_exposure",
    "set_gain",
    "start_stream",
    "stop_stream",
    "show",
    "move_to",
    "move_by",
    "home",
    "wait",
    "read",
}


class Recorder:
    """A device stand-in: forwards everything, notes who called the blocking methods."""

    def __init__(self, device, calls: list):
        object.__setattr__(self, "_device", device)
        object.__setattr__(self, "_calls", calls)

    def __getattr__(self, name):
        value = getattr(self._device, name)
        if name in BLOCKING and callable(value):

            def call(*args, **kwargs):
                self._calls.append((name, threading.current_thread() is threading.main_thread()))
                return value(*args, **kwargs)

            return call
        return value


@pytest.fixture
def recorded(qtbot, sim_bench):
    calls: list[tuple[str, bool]] = []
    bench = Bench(
        name=sim_bench.name,
        display=Recorder(sim_bench.display, calls),
        camera=Recorder(sim_bench.camera, calls),
        stages={name: Recorder(stage, calls) for name, stage in sim_bench.stages.items()},
        probe=Recorder(sim_bench.probe, calls),
        optics=sim_bench.optics,
        profile_path=sim_bench.profile_path,
        settings=sim_bench.settings,
        clock=sim_bench.clock,
        measure_settle=sim_bench.measure_settle,  # measured through the recorders
    )
    window = MainWindow(bench=bench)
    qtbot.addWidget(window)
    yield window, calls
    window.shutdown()


def idle(window):
    return not any(panel.tasks.is_busy() for panel in window.panels.values())


def test_no_device_call_happens_on_the_gui_thread(recorded, qtbot):
    window, calls = recorded
    live = window.show_panel("live")
    live.choose_pattern("grid")
    live.exposure.setValue(2000)
    live.gain.setValue(1.0)
    live.grab_one()
    live.live_button.click()
    qtbot.waitUntil(lambda: live.frames_shown >= 3, timeout=20000)
    live.live_button.click()
    live.run_auto_exposure()
    qtbot.waitUntil(lambda: idle(window), timeout=20000)
    alignment = window.show_panel("alignment")
    alignment.aid.setCurrentText("centre cross")
    alignment.move_all_to_targets()
    alignment.measure()
    window.status.refresh()
    qtbot.waitUntil(lambda: alignment.measurement is not None and idle(window), timeout=20000)
    called = {name for name, _ in calls}
    assert {"grab", "show", "move_to", "set_exposure", "start_stream", "stop_stream"} <= called
    on_gui = sorted({name for name, gui in calls if gui})
    assert on_gui == [], f"device calls on the GUI thread: {on_gui}"
