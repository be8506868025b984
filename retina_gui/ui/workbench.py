"""The state every panel shares: the bench, the chosen design, the last calibration, the log."""

from __future__ import annotations

import calendar
import threading
import time
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Signal

from hardware.base import Bench
from retina_gui.core.calibration.bench_match import bench_seed
from retina_gui.core.storage.session_log import SessionLog


class Workbench(QObject):
    """Shared model of the application; panels receive it and listen to its signals.

    `device_lock` serialises device access across panels' workers (one camera, one set of stages).
    """

    bench_changed = Signal(object)
    design_changed = Signal(object)
    focal_lengths_picked = Signal(float, float)
    calibration_changed = Signal(str, float)

    def __init__(
        self,
        bench: Bench | None = None,
        profile: str = "",
        seed: int | None = None,
        log_dir: Path | None = None,
        parent: QObject | None = None,
    ):
        super().__init__(parent)
        self.bench = bench
        self.profile = profile or (bench.name if bench is not None else "")
        self.seed = _bench_seed(bench, seed)
        self.design: Any = None
        self.calibration_label = ""
        self.calibration_time = 0.0
        self.calibration: Any = None  # the current core Calibration, shared by the panels
        self.allow_other_bench = False  # use a calibration of another camera or display
        self.device_lock = threading.RLock()
        self.log_dir = log_dir
        self._log: SessionLog | None = None

    @property
    def log(self) -> SessionLog | None:
        """The session log, opened on first use when the workbench has a log directory."""
        if self._log is None and self.log_dir is not None:
            self._log = SessionLog.create(self.log_dir, bench=self.profile, seed=self.seed)
        return self._log

    def record(self, event: str, **fields: Any) -> None:
        """Append an event to the session log (a no-op when logging is off)."""
        if self.log is not None:
            self.log.record(event, **fields)

    def set_bench(
        self, bench: Bench | None, profile: str = "", seed: int | None = None
    ) -> Bench | None:
        """Switch to `bench`; the previous bench is returned for the caller to close (in a
        worker: closing waits on the devices)."""
        previous = self.bench if self.bench is not bench else None
        self.bench = bench
        self.profile = profile or (bench.name if bench is not None else "")
        self.seed = _bench_seed(bench, seed)
        self.record("bench", profile=self.profile, seed=self.seed, connected=bench is not None)
        self.bench_changed.emit(bench)
        return previous

    def set_design(self, design: Any) -> None:
        self.design = design
        self.design_changed.emit(design)

    def pick_focal_lengths(self, relay_focal_mm: float, collimator_focal_mm: float) -> None:
        """A design picked on the feasibility map; the lens configuration takes it up."""
        self.focal_lengths_picked.emit(relay_focal_mm, collimator_focal_mm)

    def set_calibration(
        self, label: str, timestamp: float | None = None, calibration: Any = None
    ) -> None:
        """Called when a calibration is fitted or loaded; its age runs from when it was taken
        (the file's `time_utc`), not from when it was loaded."""
        self.calibration = calibration
        self.calibration_label = label
        if timestamp is None:
            timestamp = calibration_taken(calibration)
        self.calibration_time = time.time() if timestamp is None else timestamp
        self.calibration_changed.emit(label, self.calibration_time)

    def set_allow_other_bench(self, allow: bool) -> None:
        """Allow (or refuse again) a calibration made with another camera or display."""
        if allow != self.allow_other_bench:
            self.allow_other_bench = allow
            self.record("allow_other_bench", allow=allow)
            self.calibration_changed.emit(self.calibration_label, self.calibration_time)

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
        if self.bench is not None:
            self.bench.close()
            self.bench = None


def _bench_seed(bench: Bench | None, asked: int | None) -> int | None:
    """The seed a connected simulated bench was drawn from (the one asked for otherwise)."""
    return bench_seed(bench) if bench is not None and bench_seed(bench) is not None else asked


def calibration_taken(calibration: Any) -> float | None:
    """When a calibration was taken (unix seconds), from its metadata's `time_utc`."""
    stamp = getattr(calibration, "metadata", {}).get("time_utc")
    try:
        return float(calendar.timegm(time.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ")))
    except (TypeError, ValueError):
        return None
