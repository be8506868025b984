"""GUI tests run offscreen with settings and app data in a throw-away directory.

The `heartbeat` fixture checks that no action blocks the event loop: a 10 ms timer on the GUI
thread never stalls for 200 ms. A loaded machine (other test runs) delays the GUI thread by itself:
the time the GUI thread waited for a CPU (the kernel's /proc schedstat, on Linux) is taken out of
each interval, and the bound is 200 ms above a baseline measured in the same run with a worker
thread competing for the GIL.
"""

import gc
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QEventLoop, QTimer

from hardware.profile import load_bench
from retina_gui.core.imaging.centroids import detect_spots
from retina_gui.ui.common.garbage import GuiThreadCollector
from retina_gui.ui.common.workers import share_the_gil_often

_HOME = tempfile.mkdtemp(prefix="retina-ui-tests-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_HOME, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_HOME, "data")
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

STALL_LIMIT_S = 0.2  # a generous bound, not a benchmark
BASELINE_S = 1.5


@pytest.fixture(scope="session", autouse=True)
def gui_thread_garbage(qapp):
    """As in the application, cyclic garbage is collected on the GUI thread only: no test's Qt
    garbage is destroyed on a worker thread (see retina_gui.ui.common.garbage); and workers hand
    the GIL over as often (see share_the_gil_often)."""
    share_the_gil_often()
    collector = GuiThreadCollector(qapp)
    yield collector
    collector.stop()


@pytest.fixture
def sim_bench():
    """A fresh simulated bench (seed 1) per test, closed afterwards."""
    bench = load_bench("sim", seed=1)
    yield bench
    bench.close()


@pytest.fixture
def shown_panel(qtbot, sim_bench):
    """Build a panel class on the seed-1 sim bench, shown at a working size; shut down after."""
    from retina_gui.ui.workbench import Workbench

    panels = []

    def build(panel_class):
        panel = panel_class(Workbench(sim_bench, "sim", 1))
        qtbot.addWidget(panel)
        panel.resize(1300, 850)
        panel.show()
        qtbot.waitExposed(panel)
        panels.append(panel)
        return panel

    yield build
    for panel in panels:
        panel.shutdown()


def runqueue_wait_s(thread_id: int) -> float:
    """Seconds the thread has waited for a CPU so far (0 where the kernel does not say)."""
    try:
        return int(Path(f"/proc/self/task/{thread_id}/schedstat").read_text().split()[1]) * 1e-9
    except (OSError, IndexError, ValueError):
        return 0.0


class Heartbeat:
    """A 10 ms timer on the GUI thread; its longest gap, less the thread's wait for a CPU,
    bounds any stall of the event loop."""

    def __init__(self):
        self.beats: list[tuple[float, float]] = []
        self.baseline_s = 0.0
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

    def start(self) -> None:
        """Measure the same-run baseline, collect earlier tests' garbage, then start beating."""
        self.baseline_s = baseline_gap_s()
        gc.collect()  # earlier tests' garbage is not this panel's stall
        # nor is traversing their live objects: late in a long test session a full collection
        # walks every object earlier tests left, a pause of 100s of ms no single window has
        gc.freeze()
        self.beats.clear()
        self.timer.start()

    def stop(self) -> None:
        self.timer.stop()
        gc.unfreeze()

    def assert_no_stall(self, limit_s: float = STALL_LIMIT_S) -> None:
        """Stop and check the longest gap against `limit_s` above the baseline."""
        self.stop()
        assert len(self.beats) > 50, f"only {len(self.beats)} heartbeats: too short to judge"
        longest = self.longest_gap_s()
        assert longest < limit_s + self.baseline_s, (
            f"the event loop stalled for {1000 * longest:.0f} ms "
            f"(baseline {1000 * self.baseline_s:.0f} ms)"
        )


def baseline_gap_s(duration_s: float = BASELINE_S) -> float:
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
def heartbeat(qtbot):
    """A heartbeat to `start()` before the actions under test and `assert_no_stall()` after."""
    beat = Heartbeat()
    yield beat
    beat.stop()
