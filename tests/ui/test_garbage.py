"""Cyclic garbage is collected on the GUI thread only while the GUI runs."""

import gc
import threading

from PySide6.QtCore import QEventLoop, QTimer

from retina_gui.ui.common.garbage import GuiThreadCollector


class Cycle:
    """A reference cycle that records the thread its collection ran on."""

    collected_on: list[str] = []

    def __init__(self):
        self.me = self

    def __del__(self):
        Cycle.collected_on.append(threading.current_thread().name)


def run_events(ms: int) -> None:
    loop = QEventLoop()
    QTimer.singleShot(ms, loop.quit)
    loop.exec()


def test_worker_allocations_leave_collection_to_the_gui_thread(qapp):
    was_enabled = gc.isenabled()  # False under the UI tests' own collector
    gc.enable()
    collector = GuiThreadCollector(interval_ms=20)
    try:
        assert not gc.isenabled()
        Cycle.collected_on.clear()
        kept = []

        def churn() -> None:  # far past the first generation's threshold, on a worker
            for _ in range(50):
                Cycle()
            kept.append([[] for _ in range(20 * collector.thresholds[0])])

        worker = threading.Thread(target=churn, name="worker")
        worker.start()
        worker.join()
        assert Cycle.collected_on == []  # nothing collected on the worker
        run_events(300)
        assert len(Cycle.collected_on) == 50
        assert set(Cycle.collected_on) == {threading.main_thread().name}
    finally:
        collector.stop()
    assert gc.isenabled()
    if not was_enabled:
        gc.disable()
