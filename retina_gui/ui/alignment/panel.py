"""Bench alignment panel: stage targets from the lens configuration, guided moves, live checks.

Targets are the configuration's stage positions (relative to the screen) placed on the rail from
the screen stage's origin. Moves run in a worker; a manual stage asks the operator through the
GUI's OperatorPrompt ("set to X mm, confirm"). A measurement shows the dot grid on the display,
grabs a frame and fits it (retina_gui.core.alignment); each value turns green within tolerance.
"Centre the screen" and "Focus the screen" measure and move the screen mount and the screen stage
(retina_gui.core.centring, .focusing). Everything set and measured goes to the session log as it
happens.
"""

from __future__ import annotations

import math
from typing import Any

from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPlainTextEdit,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from hardware.base import CENTRING_ROLES, Bench
from retina_gui.core.alignment import (
    AlignmentMeasurement,
    AlignmentTolerances,
    alignment_dots_px,
    measure_alignment,
    measure_sensor_coverage,
    predicted_magnification_error_pct,
    stage_differences_mm,
)
from retina_gui.core.calibration.patterns import visible_region
from retina_gui.core.calibration.projection import screen_camera, screen_camera_for_bench
from retina_gui.core.centring import CENTRED_MM, Centring, centre_screen
from retina_gui.core.design.configuration import DesignReport, FacilityConfig
from retina_gui.core.focusing import Focus, focus_screen
from retina_gui.core.imaging.auto_exposure import auto_expose, saturation_dn
from retina_gui.core.imaging.display_patterns import dots, render_pattern
from retina_gui.ui.common.bench_design import bench_design
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.widgets import spin_box
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

AIDS = ("dot grid", "centre cross", "grid", "edge markers")
POLL_MS = 500
STAGE_TOLERANCE_MM = 0.05
COVERAGE_SLACK = 1e-4  # of the sensor: a few edge pixels in the half-lit threshold's noise
FAR_FROM_TARGETS_MM = 1.0  # beyond this the paraxial prediction is a distance, not an error
STALE = "STALE:"
AUTO_EXPOSURE_PERCENTILE = 99.99  # the dots light about 0.1 % of the frame
CONTINUOUS_MS = 1000
GOOD = "background:#c8f0c8; color:#0a4d0a; padding:6px; border-radius:4px"
BAD = "background:#f6c6c4; color:#7a1411; padding:6px; border-radius:4px"
IDLE = "background:#e8e8e8; color:#444; padding:6px; border-radius:4px"
COLUMNS = ("stage", "kind", "target (mm)", "position (mm)", "difference (mm)", "")


def read_positions(bench: Bench) -> dict[str, float]:
    return {name: float(stage.position_mm) for name, stage in bench.stages.items()}


def default_screen_origin_mm(bench: Bench | None) -> float:
    """Rail position of the screen: the profile's target if it gives one, else where it stands."""
    if bench is None:
        return 0.0
    targets = bench.settings.get("paraxial_targets_mm") or {}
    if "screen" in targets:
        return float(targets["screen"])
    screen = bench.stages.get("screen")
    return float(screen.position_mm) if screen is not None else 0.0


class AlignmentPanel(Panel):
    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.tolerances = AlignmentTolerances()
        self.positions: dict[str, float] = {}
        self.measurement: AlignmentMeasurement | None = None
        self.measured_at: dict[str, float] = {}  # the stage positions the measurement was made at

        self.origin = spin_box(0.0, -5000, 5000, " mm", 2)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.move_all = QPushButton("Set every stage to its target")
        self.prediction = QLabel()
        self.prediction.setWordWrap(True)
        stages_box = QGroupBox("Stages")
        stages_layout = QVBoxLayout(stages_box)
        origin_row = QHBoxLayout()
        origin_row.addWidget(QLabel("screen stage origin on the rail"))
        origin_row.addWidget(self.origin)
        origin_row.addStretch(1)
        origin_row.addWidget(self.move_all)
        stages_layout.addLayout(origin_row)
        stages_layout.addWidget(self.table)
        stages_layout.addWidget(self.prediction)

        self.aid = QComboBox()
        self.aid.addItems(AIDS)
        self.measure_button = QPushButton("Measure")
        self.continuous = QCheckBox("continuous")
        self.auto_exposure = QCheckBox("auto exposure")
        self.auto_exposure.setChecked(True)
        self.values = {
            "boresight": QLabel(),
            "rotation": QLabel(),
            "magnification": QLabel(),
            "focus": QLabel(),
        }
        self.detail = QLabel("show the dot grid and press Measure")
        self.centre_button = QPushButton("Centre the screen")
        self.centre_button.setToolTip(
            "measure where the sensor's border lands on the screen and move the screen mount "
            "(screen_x, screen_y) until it is centred"
        )
        self.centring = QLabel("screen centring: not measured")
        self.centring.setWordWrap(True)
        self.focus_button = QPushButton("Focus the screen")
        self.focus_button.setToolTip(
            "move the screen stage through focus and leave it where the dots' spots are smallest"
        )
        self.focusing = QLabel("screen focus: not measured")
        self.focusing.setWordWrap(True)
        self.coverage_button = QPushButton("Measure sensor coverage")
        self.coverage = QLabel("share of the sensor the full screen lights: not measured")
        self.coverage.setWordWrap(True)
        measure_box = QGroupBox("Alignment measurements (camera)")
        grid = QGridLayout(measure_box)
        controls = QHBoxLayout()
        controls.addWidget(QLabel("aid on the display"))
        controls.addWidget(self.aid)
        controls.addWidget(self.measure_button)
        controls.addWidget(self.continuous)
        controls.addWidget(self.auto_exposure)
        controls.addStretch(1)
        grid.addLayout(controls, 0, 0, 1, 4)
        for column, label in enumerate(self.values.values()):
            label.setAlignment(Qt.AlignmentFlag.AlignCenter)
            label.setStyleSheet(IDLE)
            label.setMinimumHeight(60)
            grid.addWidget(label, 1, column)
        grid.addWidget(self.detail, 2, 0, 1, 4)
        coverage_row = QHBoxLayout()
        coverage_row.addWidget(self.coverage_button)
        coverage_row.addWidget(self.coverage, 1)
        grid.addLayout(coverage_row, 3, 0, 1, 4)
        centring_row = QHBoxLayout()
        centring_row.addWidget(self.centre_button)
        centring_row.addWidget(self.centring, 1)
        grid.addLayout(centring_row, 4, 0, 1, 4)
        focus_row = QHBoxLayout()
        focus_row.addWidget(self.focus_button)
        focus_row.addWidget(self.focusing, 1)
        grid.addLayout(focus_row, 5, 0, 1, 4)

        self.log_view = QPlainTextEdit()
        self.log_view.setReadOnly(True)
        self.log_view.setMaximumBlockCount(500)
        log_box = QGroupBox("Session log")
        log_layout = QVBoxLayout(log_box)
        self.log_path = QLabel(
            "written to the session log as it happens"
            if workbench.log_dir is not None
            else "not written to disk: the workbench was started without a log directory"
        )
        log_layout.addWidget(self.log_path)
        log_layout.addWidget(self.log_view)

        self.table.setMaximumHeight(34 * 7)  # the rail's four stages and the screen mount's two
        self.content.addWidget(stages_box)
        self.content.addWidget(measure_box)
        self.content.addWidget(log_box, 1)

        self.poll = QTimer(self)
        self.poll.setInterval(POLL_MS)
        self.poll.timeout.connect(self.refresh_positions)
        self.repeat = QTimer(self)
        self.repeat.setInterval(CONTINUOUS_MS)
        self.repeat.timeout.connect(self._repeat_measurement)
        self.continuous.toggled.connect(self._set_continuous)
        self.measure_button.clicked.connect(self.measure)
        self.coverage_button.clicked.connect(self.measure_coverage)
        self.centre_button.clicked.connect(self.centre_screen)
        self.focus_button.clicked.connect(self.focus_screen)
        self.move_all.clicked.connect(self.move_all_to_targets)
        self.aid.currentTextChanged.connect(self.show_aid)
        self.origin.valueChanged.connect(lambda _value: self.show_table())
        workbench.design_changed.connect(lambda _design: self.show_table())
        workbench.design_changed.connect(lambda _design: self.mark_stale("the design changed"))
        workbench.bench_changed.connect(lambda _bench: self.attach_bench())
        self._show_values(None)
        self.attach_bench()

    # -- targets and stages ----------------------------------------------------------------------

    def attach_bench(self) -> None:
        bench = self.workbench.bench
        self.origin.blockSignals(True)
        self.origin.setValue(default_screen_origin_mm(bench))
        self.origin.blockSignals(False)
        widgets = (self.move_all, self.measure_button, self.continuous, self.aid)
        for widget in (*widgets, self.coverage_button, self.focus_button):
            widget.setEnabled(bench is not None)
        mount = bench is not None and all(role in bench.stages for role in CENTRING_ROLES)
        self.centre_button.setEnabled(mount)
        self.centring.setStyleSheet("")
        self.centring.setText(
            "screen centring: not measured"
            if mount
            else "screen centring: this bench has no screen mount axes (screen_x, screen_y); "
            "centre the screen by hand on the boresight offset"
        )
        self.positions = {}
        self.show_table()
        if bench is None:
            self.poll.stop()
        else:
            self.refresh_positions()
            self.poll.start()

    def design(self) -> tuple[FacilityConfig, DesignReport] | None:
        """The lens configuration's design, else the one the bench profile declares."""
        if self.workbench.design is not None:
            return self.workbench.design
        bench = self.workbench.bench
        if bench is None:
            return None
        return bench_design(bench)

    def targets_mm(self) -> dict[str, float]:
        """Rail targets of the stages from the design, placed from the screen stage's origin."""
        design = self.design()
        if design is None:
            return {}
        _, report = design
        origin = self.origin.value() - report.stage_targets_mm["screen"]
        return {role: origin + value for role, value in report.stage_targets_mm.items()}

    def differences_mm(self) -> dict[str, float]:
        return stage_differences_mm(self.positions, self.targets_mm())

    def refresh_positions(self) -> None:
        """Read the stage positions in a worker (a real controller answers over a serial line)."""
        bench = self.workbench.bench
        if bench is not None and "positions" not in self.tasks.active_names():
            self.tasks.submit("positions", lambda _p: read_positions(bench), self._on_positions)

    def _on_positions(self, positions: dict[str, float]) -> None:
        if positions != self.positions:
            self.positions = positions
            self.show_table()
            self.check_measurement_still_holds()

    def check_measurement_still_holds(self) -> None:
        """A measurement describes the stages where they stood: once one has moved, it is stale."""
        moved = {
            name: self.positions[name] - then
            for name, then in self.measured_at.items()
            if name in self.positions and abs(self.positions[name] - then) > STAGE_TOLERANCE_MM
        }
        if moved:
            name, delta = max(moved.items(), key=lambda item: abs(item[1]))
            self.mark_stale(f"the {name} stage moved by {delta:+.2f} mm")

    def show_table(self) -> None:
        bench = self.workbench.bench
        targets = self.targets_mm()
        differences = self.differences_mm()
        names = list(bench.stages) if bench is not None else list(targets)
        self.table.setRowCount(len(names))
        for row, name in enumerate(names):
            stage = bench.stages.get(name) if bench is not None else None
            cells = (
                name,
                stage.kind if stage is not None else "",
                f"{targets[name]:.2f}" if name in targets else "—",
                f"{self.positions[name]:.2f}" if name in self.positions else "—",
                f"{round(differences[name], 2) + 0.0:+.2f}" if name in differences else "—",
            )
            for column, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if column == 4 and name in differences:
                    good = abs(differences[name]) <= STAGE_TOLERANCE_MM
                    item.setBackground(QColor("#c8f0c8") if good else QColor("#f6e3a1"))
                self.table.setItem(row, column, item)
            if stage is not None and name in targets:
                verb = "Set by hand…" if stage.kind == "manual" else "Move to target"
                button = QPushButton(verb)
                button.clicked.connect(lambda _c=False, n=name: self.move_to_target(n))
                self.table.setCellWidget(row, 5, button)
        self._show_prediction()

    def _show_prediction(self) -> None:
        design = self.design()
        targets = self.targets_mm()
        if design is None or not self.positions or not set(targets) <= set(self.positions):
            self.prediction.setText("")
            return
        _, report = design
        relay = float(report.relay.focal_mm) if report.relay is not None else None
        coverage = f"Design: {report.coverage_text()}. "
        predicted = predicted_magnification_error_pct(
            self.positions,
            targets,
            float(report.collimator.focal_mm),
            relay,
            report.principal_offsets_mm(),
        )
        text = coverage + (
            f"Paraxial magnification error of the stages as they stand, against this design's "
            f"targets: {predicted:+.2f} %"
        )
        worst = max(abs(d) for d in self.differences_mm().values())
        if worst > FAR_FROM_TARGETS_MM:
            text += (
                f". The stages are up to {worst:.1f} mm from the targets: this figure says how "
                "far they are from the design, not how the bench images; set every stage to its "
                "target, then compare it with the measured magnification error below"
            )
        self.prediction.setText(text)

    def move_to_target(self, name: str) -> None:
        targets = self.targets_mm()
        if name in targets:
            self.move_stage(name, targets[name])

    def move_all_to_targets(self) -> None:
        """Move every stage to its target; none moves when any target is outside its limits."""
        bench = self.workbench.bench
        if bench is None:
            return
        targets = {n: t for n, t in self.targets_mm().items() if n in bench.stages}
        outside = [
            f"stage '{name}' target {target:.2f} mm is outside its soft limits "
            f"[{low:g}, {high:g}] mm"
            for name, target in targets.items()
            for low, high in [bench.stages[name].limits_mm]
            if not low <= target <= high
        ]
        if outside:
            self.banner.show_message(
                "No stage moved: " + "; ".join(outside) + ". Change the screen stage origin so "
                "every target fits, or widen limits_mm in the bench profile if the mechanics "
                "allow it."
            )
            return
        for name, target in targets.items():
            self.move_stage(name, target)

    def move_stage(self, name: str, target_mm: float) -> None:
        """Move (or have the operator set) stage `name` to `target_mm`, in a worker."""
        bench = self.workbench.bench
        if bench is None:
            return
        stage = bench.stages[name]
        lock = self.workbench.device_lock

        def move(progress):
            progress(0.0, f"{name} → {target_mm:.2f} mm")
            with lock:
                stage.move_to(target_mm)
                stage.wait()
            return float(stage.position_mm)

        def moved(position: float) -> None:
            self.positions = {**self.positions, name: position}
            self.show_table()
            self.log(
                "stage_set", stage=name, target_mm=target_mm, position_mm=position, kind=stage.kind
            )

        self.tasks.submit(f"move {name}", move, moved)

    # -- display aids and measurements -----------------------------------------------------------

    def show_aid(self, name: str) -> None:
        bench = self.workbench.bench
        if bench is None:
            return
        display = bench.display
        if name == "dot grid":
            frame = dots(
                display.width, display.height, self.dot_grid(), bit_depth=display.bit_depth
            )
        else:
            frame = render_pattern(name, display.width, display.height, display.bit_depth)
        self.tasks.submit("display aid", lambda _p: display.show(frame), key="aid")
        self.log("display_aid", aid=name)

    def dot_grid(self):
        """The jittered dot grid the measurement associates (robust to a bench far off)."""
        bench = self.workbench.bench
        display = bench.display
        # over the screen box the nominal design shows the camera (its coverage margin aside)
        seen = visible_region(self.expected_screen_camera(), bench.camera.intrinsics)
        return alignment_dots_px(display.width, display.height, seen=seen)

    def expected_screen_camera(self):
        """K_s of the configuration (its collimator and camera FoV), else the bench's nominal."""
        bench = self.workbench.bench
        design = self.design()
        if design is None:
            return screen_camera_for_bench(bench)
        _, report = design
        display = bench.display
        return screen_camera(
            display.width,
            display.height,
            display.pixel_pitch_mm,
            float(report.collimator.focal_mm),
            report.fov_deg if report.relay is not None else None,
            inverted=report.relay is not None,
            coverage_margin_mm=report.coverage_margin_mm,
        )

    def measure(self) -> None:
        bench = self.workbench.bench
        if bench is None:
            return
        if self.aid.currentText() != "dot grid":
            self.aid.setCurrentText("dot grid")  # the measurement needs the dots on the display
        display, camera = bench.display, bench.camera
        grid = self.dot_grid()
        frame = dots(display.width, display.height, grid, bit_depth=display.bit_depth)
        screen = self.expected_screen_camera()
        lock = self.workbench.device_lock
        expose = self.auto_exposure.isChecked()

        def run(progress):
            with lock:
                progress(0.1, "dot grid on the display")
                bench.show(frame)  # and wait until the camera sees it alone
                if expose:  # unsaturated spots for the focus metric
                    progress(0.2, "exposure")
                    image = auto_expose(camera, percentile=AUTO_EXPOSURE_PERCENTILE).frame
                else:
                    progress(0.3, "grabbing")
                    image = camera.grab()
                positions = read_positions(bench)  # where the stages stood for this frame
            progress(0.6, "fitting")
            result = measure_alignment(
                image.data, grid, screen, camera.intrinsics, saturation_dn(image.bit_depth)
            )
            return result, positions

        self.tasks.submit(
            "alignment measurement", run, self.show_measurement, self.measurement_failed, "measure"
        )

    def measure_coverage(self) -> None:
        """The share of the sensor the full screen lights, on the live image (section 4)."""
        bench = self.workbench.bench
        if bench is None:
            return
        lock = self.workbench.device_lock

        def run(progress):
            with lock:
                progress(0.2, "full screen and dark frames")
                return measure_sensor_coverage(bench)

        self.tasks.submit(
            "sensor coverage", run, self.show_coverage, self.coverage_failed, "coverage"
        )

    def centre_screen(self) -> None:
        """Measure and move the screen mount until the image is centred on the sensor."""
        self._screen_step("screen centring", "centre", centre_screen, self.show_centring)

    def _screen_step(self, name: str, key: str, step, shown) -> None:
        """Run `step(bench, screen camera, progress, cancel)` in a worker holding the devices;
        `shown(result, positions)` once it is done, a banner naming `name` if it fails."""
        bench = self.workbench.bench
        if bench is None:
            return
        screen = self.expected_screen_camera()
        lock = self.workbench.device_lock

        def run(progress):
            with lock:
                result = step(bench, screen, progress=progress, cancel=progress.cancel_event)
                return result, read_positions(bench)

        def failed(error: Exception) -> None:
            self.banner.show_message(f"{name}: {user_message(error)}")

        self.tasks.submit(name, run, lambda done: shown(*done), failed, key)

    def show_centring(self, steps: list[Centring], positions: dict[str, float]) -> None:
        self.positions = positions
        last = steps[-1]
        mount = ", ".join(f"{role} {self.positions[role]:+.3f} mm" for role in CENTRING_ROLES)
        centred = last.move_norm_mm <= CENTRED_MM and last.spare_mm >= 0
        self.centring.setText(
            f"screen centred in {len(steps)} measurement(s): {mount}; the sensor's border sees "
            f"the screen {last.spare_mm:.3f} mm inside its edges at the worst "
            f"(was {steps[0].spare_mm:+.3f} mm)"
            if centred
            else f"screen mount at {mount}: {last.move_norm_mm:.3f} mm still to move and the "
            f"border {last.spare_mm:+.3f} mm inside the screen; press Centre again"
        )
        self.centring.setStyleSheet(GOOD if centred else BAD)
        self.show_table()
        self.check_measurement_still_holds()
        self.log("screen_centred", steps=len(steps), spare_mm=last.spare_mm, mount_mm=mount)

    def focus_screen(self) -> None:
        """Move the screen stage through focus to where the dots' spots are smallest."""
        self._screen_step("screen focus", "focus", focus_screen, self.show_focus)

    def show_focus(self, focus: Focus, positions: dict[str, float]) -> None:
        self.positions = positions
        first = focus.samples[0][1]
        self.focusing.setText(
            f"screen stage focused at {focus.position_mm:.3f} mm: spot σ {focus.spot_sigma_px:.2f}"
            f" px (through focus from {first:.2f} px, {len(focus.samples)} frames)"
        )
        self.focusing.setStyleSheet(
            GOOD if focus.spot_sigma_px <= self.tolerances.spot_sigma_px else BAD
        )
        self.show_table()
        self.check_measurement_still_holds()
        self.log("screen_focused", position_mm=focus.position_mm, spot_sigma_px=focus.spot_sigma_px)

    def show_coverage(self, fraction: float) -> None:
        whole = fraction >= 1.0 - COVERAGE_SLACK
        self.coverage.setText(
            f"share of the sensor the full screen lights: {100 * fraction:.2f} %"
            + ("" if whole else ": the screen does not reach the whole sensor")
        )
        self.coverage.setStyleSheet(GOOD if whole else BAD)
        self.log("sensor_coverage", fraction=fraction)

    def coverage_failed(self, error: Exception) -> None:
        self.banner.show_message(f"sensor coverage: {user_message(error)}")

    def measurement_failed(self, error: Exception) -> None:
        """A failed measurement also ends continuous measuring (a lost camera would repeat it)."""
        text = f"alignment measurement: {user_message(error)}"
        if self.continuous.isChecked():
            self.continuous.setChecked(False)
            text += ". Continuous measuring stopped: fix the cause, then tick continuous again."
        self.banner.show_message(text)

    def _set_continuous(self, on: bool) -> None:
        if on:
            self.repeat.start()
            self.measure()
        else:
            self.repeat.stop()

    def _repeat_measurement(self) -> None:
        if "alignment measurement" not in self.tasks.active_names():
            self.measure()

    def show_measurement(self, measured: tuple[AlignmentMeasurement, dict[str, float]]) -> None:
        result, self.measured_at = measured
        self.measurement = result
        self._show_values(result)
        self.log("alignment_measured", **result.as_dict())
        self.check_measurement_still_holds()

    def mark_stale(self, why: str) -> None:
        """Grey the measured values and say why they no longer describe the bench."""
        if self.measurement is None or self.detail.text().startswith(STALE):
            return
        for label in self.values.values():
            label.setStyleSheet(IDLE)
        self.detail.setText(
            f"{STALE} {why} since this measurement; press Measure again.\n{self.detail.text()}"
        )

    def _show_values(self, result: AlignmentMeasurement | None) -> None:
        t = self.tolerances
        if result is None:
            texts = {
                "boresight": f"boresight offset\n— px (≤ {t.boresight_px:g})",
                "rotation": f"rotation\n— ° (≤ {t.rotation_deg:g})",
                "magnification": f"magnification error\n— % (≤ {t.magnification_pct:g})",
                "focus": f"focus: spot σ\n— px (≤ {t.spot_sigma_px:g})",
            }
            for key, label in self.values.items():
                label.setText(texts[key])
                label.setStyleSheet(IDLE)
            return
        dx, dy = result.boresight_offset_px
        focus = "—" if math.isnan(result.spot_sigma_px) else f"{result.spot_sigma_px:.2f}"
        texts = {
            "boresight": f"boresight offset\n{result.boresight_offset_norm_px:.1f} px "
            f"({dx:+.1f}, {dy:+.1f})",
            "rotation": f"rotation\n{result.rotation_deg:+.3f} °",
            "magnification": f"magnification error\n{result.magnification_error_pct:+.2f} %",
            "focus": f"focus: spot σ\n{focus} px",
        }
        within = result.within(t)
        for key, label in self.values.items():
            label.setText(texts[key])
            label.setStyleSheet(GOOD if within[key] else BAD)
        self.detail.setText(
            f"{result.matched_dots} of {result.shown_dots} dots matched, fit residual "
            f"{result.residual_rms_px:.2f} px RMS; tolerances: boresight {t.boresight_px:g} px, "
            f"rotation {t.rotation_deg:g}°, magnification {t.magnification_pct:g} %, "
            f"spot σ {t.spot_sigma_px:g} px"
        )

    # -- log, session, screenshot ----------------------------------------------------------------

    def log(self, event: str, **fields: Any) -> None:
        self.workbench.record(event, **fields)
        log = self.workbench.log
        if log is not None:
            self.log_path.setText(f"written to {log.path}")

        def text(value: Any) -> str:
            if isinstance(value, float):
                return f"{value:.3f}"
            if isinstance(value, tuple):
                return "(" + ", ".join(text(v) for v in value) + ")"
            return str(value)

        details = ", ".join(f"{key} {text(value)}" for key, value in fields.items())
        self.log_view.appendPlainText(f"{event}: {details}")

    def session_state(self) -> dict[str, Any]:
        return {"aid": self.aid.currentText(), "origin_mm": self.origin.value()}

    def restore_session(self, state: dict[str, Any]) -> None:
        if state.get("aid") in AIDS:
            self.aid.setCurrentText(state["aid"])

    def populate(self) -> None:
        self.measure()

    def shutdown(self) -> None:
        self.poll.stop()
        self.repeat.stop()
        super().shutdown()


register_panel("alignment", "Bench alignment", AlignmentPanel)
