"""The bench's state in the status bar: devices, stage positions, temperature, last calibration."""

from __future__ import annotations

import time
from dataclasses import dataclass

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QHBoxLayout, QLabel, QWidget

from hardware.base import CENTRING_ROLES, Bench
from retina_gui.ui.common.widgets import ElidedLabel
from retina_gui.ui.common.workers import TaskRunner
from retina_gui.ui.workbench import Workbench


@dataclass(frozen=True)
class BenchReading:
    devices: str
    stages_mm: dict[str, float]
    temperature_c: float | None


def read_bench(bench: Bench) -> BenchReading:
    """One poll of the bench (run in a worker: a real probe may take a while to answer)."""
    display = bench.display
    devices = f"{bench.name}: camera {bench.camera.name}, display {display.width}×{display.height}"
    stages = {name: float(stage.position_mm) for name, stage in bench.stages.items()}
    try:
        temperature = bench.probe.read().celsius
    except Exception:  # a flaky probe must not hide the rest of the status
        temperature = None
    return BenchReading(devices, stages, temperature)


def stages_text(stages_mm: dict[str, float]) -> str:
    """The rail stages' positions, then the screen mount's two axes as one entry."""
    rail = [f"{name} {mm:.2f} mm" for name, mm in stages_mm.items() if name not in CENTRING_ROLES]
    mount = [stages_mm[role] for role in CENTRING_ROLES if role in stages_mm]
    if len(mount) == len(CENTRING_ROLES):
        rail.append("mount x {:+.2f} y {:+.2f} mm".format(*mount))
    return "  ".join(rail)


def age_text(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s ago"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min ago"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h ago"
    return f"{seconds / 86400:.0f} days ago"


class BenchStatus(QWidget):
    """Labels refreshed by a poll every `interval_ms` in a worker (never on the GUI thread)."""

    def __init__(
        self, workbench: Workbench, interval_ms: int = 1000, parent: QWidget | None = None
    ):
        super().__init__(parent)
        self.workbench = workbench
        self.devices = ElidedLabel()
        self.stages = ElidedLabel()
        self.temperature = QLabel()
        self.calibration = QLabel()
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        for label in (self.devices, self.stages, self.temperature, self.calibration):
            layout.addWidget(label)
        self.tasks = TaskRunner(self)
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        workbench.bench_changed.connect(lambda _bench: self.refresh())
        workbench.calibration_changed.connect(lambda *_: self.show_calibration())
        self.refresh()

    def refresh(self) -> None:
        self.show_calibration()
        bench = self.workbench.bench
        if bench is None:
            self.show_reading(None)
            return
        if not self.tasks.is_busy():
            self.tasks.submit("status", lambda _progress: read_bench(bench), self.show_reading)

    def show_reading(self, reading: BenchReading | None) -> None:
        if reading is None:
            self.devices.setText("no bench connected (Bench ▸ Connect)")
            self.stages.setText("")
            self.temperature.setText("")
            return
        self.devices.setText(reading.devices)
        self.stages.setText(stages_text(reading.stages_mm))
        celsius = reading.temperature_c
        self.temperature.setText("probe: no reading" if celsius is None else f"{celsius:.2f} °C")

    def show_calibration(self) -> None:
        label = self.workbench.calibration_label
        if not label:
            self.calibration.setText("not calibrated")
        else:
            age = age_text(time.time() - self.workbench.calibration_time)
            self.calibration.setText(f"calibration {label}, {age}")

    def stop(self) -> None:
        self.timer.stop()
        self.tasks.wait_for_done()
