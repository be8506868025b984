"""Background work for every panel: one task type, one runner, one progress/cancel widget.

A task is a plain callable `fn(progress)`; `progress(fraction, message)` reports how far it got
and raises `TaskCancelled` once the user pressed Cancel, so cooperative code stops at the next
report. The runner executes tasks on its own thread pool, delivers results on the GUI thread and,
for tasks submitted under the same key, lets a newer request supersede an older one (the older one
is cancelled and its result dropped).
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from PySide6.QtCore import QObject, QRunnable, QThreadPool, QTimer, Signal, Slot
from PySide6.QtWidgets import QHBoxLayout, QLabel, QProgressBar, QPushButton, QWidget
from threadpoolctl import threadpool_limits

from retina_gui.ui.common.error_reporting import user_message

log = logging.getLogger(__name__)

Progress = Callable[[float, str], None]

# how long a thread may keep the GIL while another waits for it (Python's default is 5 ms)
GIL_SWITCH_INTERVAL_S = 0.001


def share_the_gil_often() -> None:
    """Busy worker threads (a camera stream, spot detection) hand the GIL over after 1 ms: the
    GUI thread takes it back after each of the many Qt calls of one repaint, and at 5 ms a turn
    a 5 ms repaint took 100 ms beside two busy workers."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)


class TaskCancelled(Exception):
    """Raised inside a task by its progress callback once the task was cancelled."""


@dataclass(frozen=True)
class KeptOnCancel:
    """What a task returns to be delivered even though it was cancelled (the results it had
    when it stopped, e.g. a search's candidates so far); the outcome is still "cancelled"."""

    value: Any


@dataclass
class TaskHandle:
    """What a caller keeps of a submitted task: its name, key and cancel flag."""

    name: str
    key: str | None
    generation: int
    cancel_event: threading.Event = field(default_factory=threading.Event)

    def cancel(self) -> None:
        self.cancel_event.set()

    @property
    def cancelled(self) -> bool:
        return self.cancel_event.is_set()


class _TaskSignals(QObject):
    progress = Signal(object, float, str)
    result = Signal(object, object)
    error = Signal(object, object)


class _Task(QRunnable):
    def __init__(self, handle: TaskHandle, fn: Callable[[Progress], Any], signals: _TaskSignals):
        super().__init__()
        self.handle = handle
        self.fn = fn
        self.signals = signals
        self.setAutoDelete(True)

    def run(self) -> None:
        try:
            if self.handle.cancelled:
                raise TaskCancelled(self.handle.name)
            value = self.fn(_Report(self.handle, self.signals))
        except TaskCancelled:
            self.signals.result.emit(self.handle, _CANCELLED)
        except Exception as error:  # delivered to the GUI thread as a readable message
            log.warning("task %s failed", self.handle.name, exc_info=True)
            self.signals.error.emit(self.handle, error)
        else:
            self.signals.result.emit(self.handle, value)


_CANCELLED = object()


class _Report:
    """The `progress` a task gets: a call reports, and raises TaskCancelled once the task was
    cancelled; `cancel_event` lets work that cannot report often enough stop by itself."""

    def __init__(self, handle: TaskHandle, signals: _TaskSignals) -> None:
        self.handle, self.signals = handle, signals
        self.cancel_event = handle.cancel_event

    def __call__(self, fraction: float, message: str = "") -> None:
        if self.handle.cancelled:
            raise TaskCancelled(self.handle.name)
        self.signals.progress.emit(self.handle, float(fraction), message)


@dataclass
class _Callbacks:
    on_result: Callable[[Any], None] | None
    on_error: Callable[[Exception], None] | None


class TaskRunner(QObject):
    """Runs tasks off the GUI thread; callbacks run on the GUI thread.

    Signals: `started(name)`, `progress(name, fraction, message)`, `finished(name, outcome)` with
    outcome "done", "cancelled", "superseded" or "failed", and `failed(name, message)` with a
    readable message for the user.
    """

    started = Signal(str)
    progress = Signal(str, float, str)
    finished = Signal(str, str)
    failed = Signal(str, str)
    idle = Signal()

    def __init__(self, parent: QObject | None = None, max_threads: int = 1):
        super().__init__(parent)
        self.pool = QThreadPool(self)
        self.pool.setMaxThreadCount(max_threads)
        self._signals = _TaskSignals()
        self._signals.progress.connect(self._on_progress)
        self._signals.result.connect(self._on_result)
        self._signals.error.connect(self._on_error)
        self._generation = 0
        self._latest: dict[str, int] = {}
        self._active: dict[int, tuple[TaskHandle, _Callbacks]] = {}

    def submit(
        self,
        name: str,
        fn: Callable[[Progress], Any],
        on_result: Callable[[Any], None] | None = None,
        on_error: Callable[[Exception], None] | None = None,
        key: str | None = None,
    ) -> TaskHandle:
        """Queue `fn(progress)`; with a `key`, cancel and drop every older task of that key."""
        self._generation += 1
        handle = TaskHandle(name, key, self._generation)
        if key is not None:
            self._latest[key] = handle.generation
            for other, _ in self._active.values():
                if other.key == key:
                    other.cancel()
        self._active[handle.generation] = (handle, _Callbacks(on_result, on_error))
        self.started.emit(name)
        self.pool.start(_Task(handle, fn, self._signals))
        return handle

    def is_busy(self) -> bool:
        return bool(self._active)

    def active_names(self) -> list[str]:
        return [handle.name for handle, _ in self._active.values()]

    def cancel_all(self) -> None:
        for handle, _ in self._active.values():
            handle.cancel()

    def wait_for_done(self, timeout_ms: int = 30000) -> bool:
        """Block until the pool is empty (for shutdown; never call from a panel action)."""
        return self.pool.waitForDone(timeout_ms)

    def _superseded(self, handle: TaskHandle) -> bool:
        return handle.key is not None and self._latest.get(handle.key) != handle.generation

    def _finish(
        self, handle: TaskHandle, outcome: str, deliver: Callable[[_Callbacks], None] | None = None
    ) -> None:
        """Retire a task: run its callback (if `deliver`), then announce the outcome."""
        entry = self._active.pop(handle.generation, None)
        if deliver is not None and entry is not None:
            deliver(entry[1])
        self.finished.emit(handle.name, outcome)
        if not self._active:
            self.idle.emit()

    def _dropped(self, handle: TaskHandle) -> str | None:
        if self._superseded(handle):
            return "superseded"
        return "cancelled" if handle.cancelled else None

    @Slot(object, float, str)
    def _on_progress(self, handle: TaskHandle, fraction: float, message: str) -> None:
        if self._dropped(handle) is None:
            self.progress.emit(handle.name, fraction, message)

    @Slot(object, object)
    def _on_result(self, handle: TaskHandle, value: Any) -> None:
        if isinstance(value, KeptOnCancel) and not self._superseded(handle):
            kept = value.value
            self._finish(handle, "cancelled", lambda c: c.on_result and c.on_result(kept))
            return
        dropped = self._dropped(handle) or ("cancelled" if value is _CANCELLED else None)
        if dropped is not None:
            self._finish(handle, dropped)
            return

        def deliver(callbacks: _Callbacks) -> None:
            if callbacks.on_result is not None:
                callbacks.on_result(value)

        self._finish(handle, "done", deliver)

    @Slot(object, object)
    def _on_error(self, handle: TaskHandle, error: Exception) -> None:
        dropped = self._dropped(handle)
        if dropped is not None:
            self._finish(handle, dropped)
            return

        def deliver(callbacks: _Callbacks) -> None:
            if callbacks.on_error is not None:
                callbacks.on_error(error)
            else:
                self.failed.emit(handle.name, user_message(error))

        self._finish(handle, "failed", deliver)


def debouncer(parent: QObject, delay_ms: int, callback: Callable[[], None]) -> QTimer:
    """A single-shot timer: each `start()` restarts it, so `callback` runs once the calls stop."""
    timer = QTimer(parent)
    timer.setSingleShot(True)
    timer.setInterval(delay_ms)
    timer.timeout.connect(callback)
    return timer


class ProgressBox(QWidget):
    """A progress bar, the running task's name and a Cancel button for one `TaskRunner`."""

    def __init__(self, runner: TaskRunner, parent: QWidget | None = None):
        super().__init__(parent)
        self.runner = runner
        self.label = QLabel("idle")
        self.bar = QProgressBar()
        self.bar.setRange(0, 100)
        self.bar.setMaximumWidth(220)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.label, 1)
        layout.addWidget(self.bar)
        layout.addWidget(self.cancel_button)
        runner.started.connect(self._on_started)
        runner.progress.connect(self._on_progress)
        runner.finished.connect(self._on_finished)

    def cancel(self) -> None:
        """Cancel every task; until they have stopped the box says so (no second press)."""
        names = self.runner.active_names()
        self.runner.cancel_all()
        if names:
            self.label.setText(f"cancelling {', '.join(names)}…")
            self.cancel_button.setEnabled(False)

    def _on_started(self, name: str) -> None:
        self.label.setText(f"{name}…")
        self.bar.setRange(0, 0)  # busy until the first progress report
        self.cancel_button.setEnabled(True)

    def _on_progress(self, name: str, fraction: float, message: str) -> None:
        self.bar.setRange(0, 100)
        self.bar.setValue(round(100 * min(max(fraction, 0.0), 1.0)))
        self.label.setText(f"{name}: {message}" if message else name)

    def _on_finished(self, name: str, outcome: str) -> None:
        if self.runner.is_busy():
            self.label.setText(f"{self.runner.active_names()[-1]}…")
            return
        self.bar.setRange(0, 100)
        self.bar.setValue(100 if outcome == "done" else 0)
        self.label.setText(f"{name}: {outcome}")
        self.cancel_button.setEnabled(False)


def one_blas_thread(task: Callable[[Progress], Any]) -> Callable[[Progress], Any]:
    """`task` run with OpenBLAS on one thread: its spinning helper threads starve the GUI thread
    on a busy machine and make the wizard's small least-squares fits ten times slower."""

    def run(progress: Progress) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return task(progress)

    return run
