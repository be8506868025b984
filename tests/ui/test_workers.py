"""The reusable worker: results on the GUI thread, supersession, cancel, readable failures."""

import threading

from PySide6.QtCore import QThread

from retina_gui.core.errors import RetinaError
from retina_gui.ui.common.workers import ProgressBox, TaskRunner


def test_result_arrives_on_the_gui_thread(qtbot):
    runner = TaskRunner()
    seen = {}

    def work(progress):
        progress(0.5, "half")
        return threading.get_ident()

    def done(worker_thread):
        seen["worker"] = worker_thread
        seen["gui"] = QThread.currentThread()

    with qtbot.waitSignal(runner.finished, timeout=5000) as blocker:
        runner.submit("work", work, done)
    assert blocker.args == ["work", "done"]
    assert seen["worker"] != threading.get_ident()
    assert seen["gui"] is runner.thread()


def test_a_newer_request_supersedes_an_older_one(qtbot):
    runner = TaskRunner()
    release = threading.Event()
    results, outcomes = [], []
    runner.finished.connect(lambda name, outcome: outcomes.append((name, outcome)))

    def slow(progress):
        release.wait(5)
        progress(1.0, "")  # a cooperative task stops here once superseded
        return "old"

    runner.submit("old", slow, results.append, key="map")
    runner.submit("new", lambda progress: "new", results.append, key="map")
    release.set()
    qtbot.waitUntil(lambda: not runner.is_busy(), timeout=5000)
    assert results == ["new"]
    assert ("old", "superseded") in outcomes


def test_cancel_stops_a_cooperative_task(qtbot):
    runner = TaskRunner()
    box = ProgressBox(runner)
    qtbot.addWidget(box)
    started = threading.Event()
    steps = []

    def long_task(progress):
        started.set()
        for i in range(1000):
            steps.append(i)
            progress(i / 1000, f"step {i}")
            threading.Event().wait(0.005)
        return "finished"

    results = []
    runner.submit("long", long_task, results.append)
    assert box.cancel_button.isEnabled()
    started.wait(5)
    with qtbot.waitSignal(runner.finished, timeout=5000) as blocker:
        box.cancel_button.click()
    assert blocker.args == ["long", "cancelled"]
    assert results == [] and len(steps) < 1000
    assert not box.cancel_button.isEnabled()
    assert box.label.text() == "long: cancelled"


def test_failure_reaches_the_user_as_a_readable_message(qtbot):
    runner = TaskRunner()

    def broken(progress):
        raise RetinaError("the rail length must be positive; enter a length in mm")

    with qtbot.waitSignal(runner.failed, timeout=5000) as blocker:
        runner.submit("map", broken)
    assert blocker.args == ["map", "the rail length must be positive; enter a length in mm"]
