"""Design search dialog: pick catalogue parts and search settings, run the low-aberration design
search in a worker (progress in work items, cancellable), rank its candidates, and save the chosen
one as a design file or hand it to the lens panel.

The work-item estimate counts the groups the search screens the way `group_options` builds them
(combinations with repeats of the oriented parts), without building them: a three-lens relay over
the whole catalogue is well over a million groups.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from PySide6.QtCore import QStandardPaths, Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.design.catalog import LensCatalog
from retina_gui.core.design.facility import FacilityDesign, LensGroup, save_design
from retina_gui.core.design.search import Candidate, SearchResult, SearchSpace, design_search
from retina_gui.core.errors import RetinaError
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.task_dialog import ERROR_STYLE, TaskDialog
from retina_gui.ui.common.workers import KeptOnCancel, Progress

DEFAULT_PREFIX = "AC508-"  # the 2-inch achromats start checked
TOP_ROWS = 10
TASK_NAME = "design search"
DEFAULT_FOV_DEG = SearchSpace.__dataclass_fields__["fov_deg"].default  # paper section 4.2
FOV_LIMITS_DEG = (0.1, 179.9)  # a full-cone angle strictly between 0 and 180 degrees
FOV_TIP = (
    "the cameras' full-cone FoV range the facility must serve (the CLI's --fov-min/--fov-max); "
    "a narrower range admits more designs"
)


@dataclass(frozen=True)
class WorkItems:
    """The work items a search runs: screened groups, traced pairs (at most), refinements."""

    screened: int
    pairs: int
    refine: int

    @property
    def total(self) -> int:
        return self.screened + self.pairs + self.refine


def group_count(parts: int, low: int, high: int, both: bool) -> int:
    """len(group_options(...)) for `parts` distinct parts, computed without building the groups."""
    oriented = parts * (2 if both else 1)
    return sum(math.comb(oriented + count - 1, count) for count in range(low, high + 1))


def work_items(space: SearchSpace) -> WorkItems:
    """The work items `design_search(space)` announces as its total."""
    relays = group_count(len(space.parts), *space.relay_lenses, space.both_orientations)
    collimators = group_count(len(space.parts), *space.collimator_lenses, space.both_orientations)
    pairs = min(relays, space.shortlist) * min(collimators, space.shortlist)
    return WorkItems(relays + collimators, pairs, space.refine)


def parse_objectives(text: str) -> tuple[float, ...]:
    """A comma list of objective focal lengths (mm); RetinaError in plain words otherwise."""
    if not text.strip():
        raise RetinaError("objectives: give at least one focal length in mm, e.g. 25, 50")
    values = []
    for entry in (e.strip() for e in text.split(",")):
        try:
            value = float(entry)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise RetinaError(
                f"objectives: {entry!r} is not a positive number; give focal lengths in mm "
                "separated by commas, e.g. 25, 50"
            )
        values.append(value)
    return tuple(values)


def group_text(group: LensGroup) -> str:
    """The parts in light order with the air gaps between, e.g. 'A:R +1.2+ B'."""
    text = group.parts[0]
    for gap, part in zip(group.gaps_mm, group.parts[1:], strict=True):
        text += f" +{gap:.1f}+ {part}"
    return text


def objective_worst_um(candidate: Candidate, objectives: int) -> list[float]:
    """The worst RMS spot (um) of each objective (`rms_um` is objectives x fields)."""
    per = len(candidate.rms_um) // objectives if objectives else 0
    return [max(candidate.rms_um[k * per : (k + 1) * per]) for k in range(objectives)]


def count_range(low: int, high: int) -> tuple[QSpinBox, QSpinBox, QHBoxLayout]:
    """Min and max spin boxes (1-3 lenses) side by side."""
    boxes = []
    for value in (low, high):
        box = QSpinBox()
        box.setRange(1, 3)
        box.setValue(value)
        boxes.append(box)
    row = QHBoxLayout()
    row.addWidget(QLabel("min"))
    row.addWidget(boxes[0])
    row.addWidget(QLabel("max"))
    row.addWidget(boxes[1])
    row.addStretch(1)
    return boxes[0], boxes[1], row


def fov_range(low: float, high: float) -> tuple[QDoubleSpinBox, QDoubleSpinBox, QHBoxLayout]:
    """Min and max FoV boxes (degrees, inside the (0, 180) the CLI's --fov-min/--fov-max take)
    side by side."""
    boxes = []
    for value in (low, high):
        box = QDoubleSpinBox()
        box.setRange(*FOV_LIMITS_DEG)
        box.setDecimals(1)
        box.setValue(value)
        box.setToolTip(FOV_TIP)
        boxes.append(box)
    row = QHBoxLayout()
    row.addWidget(boxes[0], 1)
    row.addWidget(QLabel("to"))
    row.addWidget(boxes[1], 1)
    return boxes[0], boxes[1], row


def int_box(value: int, low: int, high: int) -> QSpinBox:
    box = QSpinBox()
    box.setRange(low, high)
    box.setValue(value)
    return box


class DesignSearchDialog(TaskDialog):
    """The design search over a lens catalogue; emits `design_chosen` for the lens panel."""

    design_chosen = Signal(object)  # FacilityDesign
    task_name = TASK_NAME

    def __init__(self, catalog: LensCatalog, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("Design search")
        self.catalog = catalog
        self.result: SearchResult | None = None
        self.rows: list[Candidate] = []
        self.chosen: Candidate | None = None
        self.progress.bar.setMaximumWidth(16777215)

        inputs = QVBoxLayout()
        inputs.addWidget(self._parts_box())
        inputs.addWidget(self._settings_box())
        self.estimate = QLabel()
        self.estimate.setWordWrap(True)
        self.start_button = QPushButton("Start")
        self.start_button.clicked.connect(self.start)
        inputs.addWidget(self.estimate)
        inputs.addWidget(self.start_button)

        left = QWidget()
        left.setLayout(inputs)
        left.setMaximumWidth(380)
        inputs.setContentsMargins(0, 0, 0, 0)
        columns = QHBoxLayout()
        columns.addWidget(left)
        columns.addWidget(self._results_box(), 1)
        layout = QVBoxLayout(self)
        layout.addLayout(columns, 1)
        layout.addWidget(self.message)
        layout.addWidget(self.progress)

        self.tasks.finished.connect(self._on_finished)
        self.update_estimate()
        self.resize(1420, 720)

    # -- layout ----------------------------------------------------------------------------------

    def _parts_box(self) -> QGroupBox:
        self.filter_edit = QLineEdit()
        self.filter_edit.setPlaceholderText("filter parts, e.g. AC508 or LA1")
        self.filter_edit.setClearButtonEnabled(True)
        self.parts_list = QListWidget()
        for part in self.catalog.parts():
            item = QListWidgetItem(part)
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            checked = part.startswith(DEFAULT_PREFIX)
            item.setCheckState(Qt.CheckState.Checked if checked else Qt.CheckState.Unchecked)
            self.parts_list.addItem(item)
        self.check_button = QPushButton("Check shown")
        self.uncheck_button = QPushButton("Uncheck shown")
        self.check_button.clicked.connect(lambda: self.check_shown(True))
        self.uncheck_button.clicked.connect(lambda: self.check_shown(False))
        self.filter_edit.textChanged.connect(self.apply_filter)
        self.parts_list.itemChanged.connect(self.update_estimate)
        buttons = QHBoxLayout()
        buttons.addWidget(self.check_button)
        buttons.addWidget(self.uncheck_button)
        box = QGroupBox("Catalogue parts")
        layout = QVBoxLayout(box)
        layout.addWidget(self.filter_edit)
        layout.addWidget(self.parts_list, 1)
        layout.addLayout(buttons)
        return box

    def _settings_box(self) -> QGroupBox:
        self.relay_min, self.relay_max, relay_row = count_range(1, 3)
        self.collimator_min, self.collimator_max, collimator_row = count_range(1, 2)
        self.fov_min, self.fov_max, fov_row = fov_range(*DEFAULT_FOV_DEG)
        self.both_orientations = QCheckBox("each lens either way round")
        self.both_orientations.setChecked(True)
        self.objectives = QLineEdit("25, 50")
        self.fnum = QDoubleSpinBox()
        self.fnum.setRange(0.5, 32.0)
        self.fnum.setDecimals(2)
        self.fnum.setValue(2.8)
        self.shortlist = int_box(8, 1, 1000)
        self.refine = int_box(6, 0, 1000)
        self.evaluations = int_box(40, 1, 100000)
        self.prefer_within = QDoubleSpinBox()
        self.prefer_within.setRange(0.0, 100.0)
        self.prefer_within.setDecimals(0)
        self.prefer_within.setSuffix(" %")
        self.prefer_within.setValue(10.0)
        self.prefer_within.setToolTip(
            "among the candidates whose worst spot is within this margin of the best, choose the "
            "longest focal lengths (paper section 4.3); 0 %: the smallest worst spot"
        )
        self.scheduler = QLineEdit()
        self.scheduler.setPlaceholderText("empty: in this process")
        self.scheduler.setToolTip(
            "a Dask distributed scheduler address, e.g. tcp://host:8786, runs the work items on "
            "that cluster; empty runs them in this process"
        )
        box = QGroupBox("Search")
        form = QFormLayout(box)
        form.addRow("relay lenses", relay_row)
        form.addRow("collimator lenses", collimator_row)
        form.addRow("orientations", self.both_orientations)
        form.addRow("objectives (mm)", self.objectives)
        form.addRow("f-number", self.fnum)
        form.addRow("camera FoV (°)", fov_row)
        form.addRow("shortlist per group", self.shortlist)
        form.addRow("pairs refined", self.refine)
        form.addRow("least-squares evaluations", self.evaluations)
        form.addRow("prefer longer focal lengths within", self.prefer_within)
        form.addRow("Dask scheduler", self.scheduler)
        for spin in (self.relay_min, self.relay_max, self.collimator_min, self.collimator_max):
            spin.valueChanged.connect(self.update_estimate)
        for spin in (self.shortlist, self.refine, self.evaluations):
            spin.valueChanged.connect(self.update_estimate)
        for spin in (self.fnum, self.fov_min, self.fov_max):
            spin.valueChanged.connect(self.update_estimate)
        self.both_orientations.toggled.connect(self.update_estimate)
        self.objectives.textChanged.connect(self.update_estimate)
        return box

    def _results_box(self) -> QGroupBox:
        self.table = QTableWidget(0, 0)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.verticalHeader().setVisible(False)
        self.table.itemSelectionChanged.connect(self._on_selection)
        self.save_button = QPushButton("Save design…")
        self.use_button = QPushButton("Use in lens panel")
        self.save_button.clicked.connect(self.save)
        self.use_button.clicked.connect(self.use_in_panel)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.save_button)
        buttons.addWidget(self.use_button)
        box = QGroupBox(
            f"Ranked candidates, RMS spot radii (top {TOP_ROWS}; refined first, then traced pairs)"
        )
        layout = QVBoxLayout(box)
        layout.addWidget(self.table, 1)
        layout.addLayout(buttons)
        self._show_candidates([], [])
        return box

    # -- inputs ----------------------------------------------------------------------------------

    def apply_filter(self, text: str) -> None:
        """Show only the parts containing `text` (case-insensitive)."""
        needle = text.strip().upper()
        for row in range(self.parts_list.count()):
            item = self.parts_list.item(row)
            item.setHidden(needle not in item.text().upper())

    def check_shown(self, checked: bool) -> None:
        """Check or uncheck every part the filter shows."""
        state = Qt.CheckState.Checked if checked else Qt.CheckState.Unchecked
        self.parts_list.blockSignals(True)
        for row in range(self.parts_list.count()):
            item = self.parts_list.item(row)
            if not item.isHidden():
                item.setCheckState(state)
        self.parts_list.blockSignals(False)
        self.update_estimate()

    def checked_parts(self) -> tuple[str, ...]:
        items = (self.parts_list.item(row) for row in range(self.parts_list.count()))
        return tuple(i.text() for i in items if i.checkState() == Qt.CheckState.Checked)

    def space(self) -> SearchSpace:
        """The search the inputs describe; RetinaError saying what to fix."""
        parts = self.checked_parts()
        if not parts:
            raise RetinaError("check at least one catalogue part to search")
        for name, low, high in (
            ("relay", self.relay_min, self.relay_max),
            ("collimator", self.collimator_min, self.collimator_max),
        ):
            if low.value() > high.value():
                raise RetinaError(
                    f"{name} lenses: the minimum {low.value()} is above the maximum {high.value()}"
                )
        fov = (self.fov_min.value(), self.fov_max.value())
        if not fov[0] < fov[1]:
            raise RetinaError(
                f"camera FoV: the minimum {fov[0]:g}° must be below the maximum {fov[1]:g}°; "
                "lower the minimum or raise the maximum"
            )
        return SearchSpace(
            parts,
            relay_lenses=(self.relay_min.value(), self.relay_max.value()),
            collimator_lenses=(self.collimator_min.value(), self.collimator_max.value()),
            both_orientations=self.both_orientations.isChecked(),
            objectives_mm=parse_objectives(self.objectives.text()),
            fnum=self.fnum.value(),
            shortlist=self.shortlist.value(),
            refine=self.refine.value(),
            max_nfev=self.evaluations.value(),
            prefer_within=self.prefer_within.value() / 100,
            fov_deg=fov,
        )

    def update_estimate(self) -> None:
        """State the work items of the current inputs, or why they cannot be searched."""
        try:
            items = work_items(self.space())
        except RetinaError as error:
            self.estimate.setStyleSheet(ERROR_STYLE)
            self.estimate.setText(f"Cannot start: {error}.")
            self.start_button.setEnabled(False)
            return
        self.estimate.setStyleSheet("")
        self.estimate.setText(
            f"<b>{items.total:,}</b> work items: {items.screened:,} groups screened + "
            f"{items.pairs:,} pairs (at most) + {items.refine:,} refinements"
        )
        self.start_button.setEnabled(not self.tasks.is_busy())

    # -- running ---------------------------------------------------------------------------------

    def start(self) -> None:
        """Run the search the inputs describe in the dialog's worker."""
        try:
            space = self.space()
        except RetinaError as error:
            self._say(f"Cannot start: {error}.", error=True)
            return
        scheduler = self.scheduler.text().strip() or None
        catalog = self.catalog

        def search(progress: Progress) -> SearchResult | KeptOnCancel:
            cancel = progress.cancel_event  # checked between spot traces: Cancel within a second

            def report(fraction: float, message: str) -> None:
                if not cancel.is_set():
                    progress(fraction, message)

            result = design_search(space, catalog, report, cancel, scheduler=scheduler)
            return result if result.complete else KeptOnCancel(result)

        self.result, self.chosen = None, None
        self._show_candidates([], [])
        self.start_button.setEnabled(False)
        self._say(f"Searching {len(space.parts)} parts…")
        self.tasks.submit(TASK_NAME, search, self.show_result, self._on_error)

    def _on_finished(self, _name: str, outcome: str) -> None:
        if outcome == "cancelled" and self.result is None:
            self._say("The design search was cancelled before any pair was traced; no result.")
        self.update_estimate()

    # -- results ---------------------------------------------------------------------------------

    def show_result(self, result: SearchResult) -> None:
        """The ranked candidates (top rows, plus the best if it ranks lower), best selected."""
        self.result = result
        rows = result.ranked[:TOP_ROWS]
        if not any(c is result.best for c in rows):
            rows.append(result.best)
        objectives = [float(f) for f in result.notes.get("objectives_mm", ())]
        self._show_candidates(rows, objectives)
        best = next(index for index, c in enumerate(rows) if c is result.best)
        self.table.selectRow(best)
        stopped = "" if result.complete else "Cancelled: ranked from what was done; "
        self._say(
            f"{stopped}{result.evaluated:,} work items evaluated; best worst-case RMS spot "
            f"{result.best.worst_rms_um:.1f} µm (row {best + 1})."
        )

    def _show_candidates(self, rows: list[Candidate], objectives: list[float]) -> None:
        headers = [
            ("relay", "relay parts in light order, +gap (mm)+ between"),
            ("collimator", "collimator parts in light order, +gap (mm)+ between"),
            ("f_r (mm)", "relay equivalent focal length"),
            ("f_c (mm)", "collimator equivalent focal length"),
            ("worst (µm)", "worst RMS spot radius over every objective and field"),
            *(
                (f"{f:g} mm (µm)", f"worst RMS spot radius with the {f:g} mm objective")
                for f in objectives
            ),
            ("refined", "gaps, screen focus and camera fitted (costs from the spot table)"),
        ]
        self.rows = rows
        self.table.clear()
        self.table.setColumnCount(len(headers))
        for column, (text, tip) in enumerate(headers):
            item = QTableWidgetItem(text)
            item.setToolTip(tip)
            self.table.setHorizontalHeaderItem(column, item)
        self.table.setRowCount(len(rows))
        for row, candidate in enumerate(rows):
            texts = [
                group_text(candidate.relay),
                group_text(candidate.collimator),
                f"{candidate.relay_focal_mm:.2f}",
                f"{candidate.collimator_focal_mm:.2f}",
                f"{candidate.worst_rms_um:.1f}",
                *(f"{v:.1f}" for v in objective_worst_um(candidate, len(objectives))),
                "yes" if candidate.screen_shifts_mm else "no",
            ]
            for column, text in enumerate(texts):
                self.table.setItem(row, column, QTableWidgetItem(text))
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self._update_buttons()

    def _on_selection(self) -> None:
        selected = self.table.selectionModel().selectedRows()
        self.chosen = self.rows[selected[0].row()] if selected else None
        self._update_buttons()

    def _update_buttons(self) -> None:
        for button in (self.save_button, self.use_button):
            button.setEnabled(self.chosen is not None)

    def chosen_design(self, name: str = "design-search") -> FacilityDesign:
        """The chosen candidate as a design, with the search's notes (as `SearchResult.design`)."""
        if self.result is None or self.chosen is None:
            raise RetinaError("run the design search and choose a candidate first")
        notes = self.result.notes
        description = (
            f"Found by the design search over {', '.join(notes.get('parts_searched', []))} "
            f"for {', '.join(f'{f:g}' for f in notes.get('objectives_mm', []))} mm objectives "
            f"at f/{notes.get('fnum', math.nan):g}; worst RMS spot "
            f"{self.chosen.worst_rms_um:.1f} µm."
        )
        return replace(self.result, best=self.chosen).design(name, description)

    def save(self) -> None:
        """Ask where to save the chosen candidate, then write it."""
        documents = QStandardPaths.writableLocation(
            QStandardPaths.StandardLocation.DocumentsLocation
        )
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Save design",
            str(Path(documents) / "design-search.toml"),
            "Design files (*.toml)",
        )
        if path:
            self.save_design_to(Path(path))

    def save_design_to(self, path: Path) -> None:
        """Write the chosen candidate as a design TOML named after the file."""
        path = path if path.suffix == ".toml" else path.with_suffix(".toml")
        try:
            save_design(self.chosen_design(path.stem), path)
        except (RetinaError, OSError) as error:
            self._say(f"The design was not saved: {user_message(error)}", error=True)
            return
        self._say(f"Saved {path}.")

    def use_in_panel(self) -> None:
        """Hand the chosen candidate to the lens panel."""
        try:
            design = self.chosen_design()
        except RetinaError as error:
            self._say(str(error), error=True)
            return
        self.design_chosen.emit(design)
        self._say("Sent the chosen design to the lens panel.")
