"""No panel action blocks the event loop: a 10 ms heartbeat never stalls for 200 ms.

A loaded machine (other test runs) delays the GUI thread by itself: the time the GUI thread waited
for a CPU (the kernel's /proc schedstat, on Linux) is taken out of each interval, and the bound is
200 ms above a baseline measured in the same run with a worker thread competing for the GIL.
"""

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QEventLoop, QTimer

from retina_gui.core.calibration.centroids import detect_spots
from retina_gui.ui.main_window import MainWindow

STALL_LIMIT_S = 0.2  # a generous bound, not a benchmark


def runqueue_wait_s(thread_id: int) -> float:
    """Seconds the thread has waited for a CPU so far (0 where the kernel does not say)."""
    try:
        return int(Path(f"/proc/self/task/{thread_id}/schedstat").read_text().split()[1]) * 1e-9
    except (OSError, IndexError, ValueError):
        return 0.0


class Heartbeat:
    def __init__(self):
        self.beats: list[tuple[float, float]] = []
        self.thread_id = threading.get_native_id()  # built on the GUI thread
        self.timer = QTimer()
        self.timer.setInterval(10)
        self.timer.timeout.connect(self._beat)

    def _beat(self) -> None:
        self.beats.append((time.monotonic(), runqueue_wait_s(self.thread_id)))

    def longest_gap_s(self) -> float:
        """The longest interval between beats, less the GUI thread's own wait for a CPU."""
        pairs = zip(self.beats, self.beats[1:], strict=False)
        return max((t1 - t0) - (w1 - w0) for (t0, w0), (t1, w1) in pairs)


def baseline_gap_s(duration_s: float = 1.5) -> float:
    """The heartbeat's longest gap while a worker runs numpy spot detection and nothing else."""
    heartbeat = Heartbeat()
    stop = threading.Event()
    image = np.random.default_rng(0).poisson(60, (1536, 2048)).astype(np.uint16)

    def compete() -> None:
        while not stop.is_set():
            detect_spots(image)

    worker = threading.Thread(target=compete)
    heartbeat.timer.start()
    worker.start()
    loop = QEventLoop()
    QTimer.singleShot(int(duration_s * 1000), loop.quit)
    loop.exec()
    stop.set()
    worker.join()
    heartbeat.timer.stop()
    return heartbeat.longest_gap_s()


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


def test_panel_actions_never_stall_the_event_loop(window, qtbot):
    qtbot.waitUntil(lambda: idle(window), timeout=20000)  # start-up work (catalogue, map)
    baseline = baseline_gap_s()
    heartbeat = Heartbeat()
    heartbeat.timer.start()
    feasibility = window.show_panel("feasibility")
    feasibility.grid_size.setValue(200)
    feasibility.recompute()
    qtbot.waitUntil(lambda: idle(window), timeout=20000)
    feasibility.pick(82.8, 86.8)
    lenses = window.show_panel("lenses")
    lenses.relay_table.item(0, 1).setText("85")
    live = window.show_panel("live")
    live.pattern.setCurrentText("dots")
    live.live_button.click()
    qtbot.waitUntil(lambda: live.frames_shown >= 5, timeout=20000)
    live.live_button.click()
    live.run_auto_exposure()
    qtbot.waitUntil(lambda: idle(window), timeout=20000)
    alignment = window.show_panel("alignment")
    alignment.move_stage("relay", alignment.targets_mm()["relay"] + 1.0)
    alignment.measure()
    qtbot.waitUntil(lambda: alignment.measurement is not None and idle(window), timeout=20000)
    heartbeat.timer.stop()
    assert len(heartbeat.beats) > 50
    longest = heartbeat.longest_gap_s()
    assert longest < STALL_LIMIT_S + baseline, (
        f"the event loop stalled for {1000 * longest:.0f} ms (baseline {1000 * baseline:.0f} ms)"
    )
