"""Lens configuration panel: relay and collimator lens lists, the camera, and what they give.

Shows the equivalent focal lengths and principal planes, magnification, stage targets, s_cam,
L%max and the vignetting verdict; a to-scale schematic of screen, lenses and camera pupil with the
extremal rays; ray-traced spot diagrams with the camera pupil at its least-vignetting distance or
fitted by the tracer inside the vignetting limit (best focus, which also moves the camera stage
target); and the camera envelope of the configuration (section 4.3). A catalogue part enters
as its real prescription: its focal length and radius cells show the prescription's and are read
only; clearing the part leaves a thin lens of that focal length.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QSignalBlocker, Qt
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from hardware.base import Bench
from hardware.config import shipped_names
from hardware.presets import load_camera_preset
from retina_gui.core.design.catalog import LensCatalog, bundled_catalog, read_lens_files
from retina_gui.core.design.configuration import (
    CameraSpec,
    DesignReport,
    FacilityConfig,
    LensElement,
    LensSystem,
    catalog_element,
    config_from_design,
    evaluate,
    with_camera_shift,
    with_focus_shift,
)
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    FacilityDesign,
    facility_spots,
    focus_facility,
    load_design,
    spot_table,
)
from retina_gui.core.design.tracer import gauss_pupil, hexapolar
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.envelope import camera_envelope, sensor_diagonals_mm
from retina_gui.core.preliminary.feasibility import INCH_MM
from retina_gui.core.preliminary.paraxial import SCREEN_HEIGHT_MM
from retina_gui.ui.common.bench_design import bench_config, camera_from_preset
from retina_gui.ui.common.widgets import spin_box
from retina_gui.ui.lenses.search_dialog import DesignSearchDialog
from retina_gui.ui.lenses.tolerance_dialog import ToleranceDialog
from retina_gui.ui.lenses.views import draw_schematic, draw_spots, results_html, verdict_html
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

CUSTOM = "custom"
NO_DESIGN = "—"
DEFAULT_CAMERA = "cam-25mm"
PAPER_DESIGN = (82.8, 86.8)  # f_r, f_c of the final design (section 4.3)
ENVELOPE_FOCAL_MM = np.linspace(8.0, 100.0, 93)
ENVELOPE_DIAGONAL_MM = np.linspace(4.0, 20.0, 81)
# camera placement choice -> focus_facility(camera=..., criterion=...)
CAMERA_PLACEMENTS = {"least vignetting": ("vignetting", "sum"), "best focus": ("best", "worst")}
PRESCRIPTION_TIP = "from the catalogue prescription (587.6 nm); clear the part for a thin lens"
GAP_TOLERANCE_MM = 1e-3  # the lens tables show gaps to 6 significant digits
UNDO_DEPTH = 20  # replacements of the lens lists that Undo can take back


def same_groups(kept: FacilityDesign, traced: FacilityDesign) -> bool:
    """Both designs have the same parts and (to the tables' precision) the same air gaps."""
    return all(
        a.parts == b.parts
        and bool(np.allclose(a.gaps_mm, b.gaps_mm, rtol=0.0, atol=GAP_TOLERANCE_MM))
        for a, b in ((kept.relay, traced.relay), (kept.collimator, traced.collimator))
    )


class LensTable(QTableWidget):
    """Editable lenses of one system: part, focal length, radius, gap to the next lens."""

    COLUMNS = ("part", "focal (mm)", "radius (mm)", "gap (mm)")
    TIPS = (
        "catalogue part (':R' mounted reversed); empty for a thin lens",
        "focal length (the prescription's for a catalogue part)",
        "clear radius",
        "air gap from this lens's last vertex to the next lens's first",
    )

    def __init__(self, parent: QWidget | None = None):
        super().__init__(0, len(self.COLUMNS), parent)
        self.setHorizontalHeaderLabels(self.COLUMNS)
        for column, tip in enumerate(self.TIPS):
            self.horizontalHeaderItem(column).setToolTip(tip)
        self.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.verticalHeader().setVisible(False)
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setMaximumHeight(130)

    def set_system(self, system: LensSystem) -> None:
        self.blockSignals(True)
        self.setRowCount(0)
        gaps = [*system.gaps_mm, 0.0] if system.lenses else []
        for lens, gap in zip(system.lenses, gaps, strict=True):
            self._append(lens, gap)
        self.blockSignals(False)
        self.itemChanged.emit(None)

    def add_lens(self, lens: LensElement) -> None:
        self._append(lens, 5.0 if self.rowCount() else 0.0)
        if self.rowCount() > 1:  # the previous last lens now has a gap after it
            self.item(self.rowCount() - 2, 3).setText(f"{5.0:g}")

    def _append(self, lens: LensElement, gap_mm: float) -> None:
        row = self.rowCount()
        self.insertRow(row)
        self._set_lens_cells(row, lens.part, f"{lens.focal_mm:g}", f"{lens.radius_mm:g}")
        self.setItem(row, 3, QTableWidgetItem(f"{gap_mm:g}"))

    def _set_lens_cells(self, row: int, part: str, focal: str, radius: str) -> None:
        """Part, focal length and radius; a catalogue part's focal length and radius read only."""
        for column, text in enumerate((part, focal, radius)):
            item = self.item(row, column)
            new = item is None
            item = QTableWidgetItem(text) if new else item
            item.setText(text)
            if column:
                editable = item.flags() | Qt.ItemFlag.ItemIsEditable
                item.setFlags(editable & ~Qt.ItemFlag.ItemIsEditable if part else editable)
                item.setToolTip(PRESCRIPTION_TIP if part else "")
            if new:
                self.setItem(row, column, item)

    def refresh_part(self, row: int, element: Callable[[str], LensElement]) -> None:
        """After the part of `row` was edited: show the new part's prescription values, or make
        the cells editable again when the part was cleared (a thin lens of the shown focal)."""
        part = self.item(row, 0).text().strip() if self.item(row, 0) else ""
        texts = [self.item(row, c).text() if self.item(row, c) else "" for c in (1, 2)]
        if part:
            try:
                lens = element(part)
            except RetinaError:
                return  # the recomputation names the unknown part
            texts = [f"{lens.focal_mm:g}", f"{lens.radius_mm:g}"]
        self.blockSignals(True)
        self._set_lens_cells(row, part, *texts)
        self.blockSignals(False)

    def remove_selected(self) -> None:
        rows = sorted({index.row() for index in self.selectedIndexes()}, reverse=True)
        for row in rows or [self.rowCount() - 1]:
            if row >= 0:
                self.removeRow(row)
        self.itemChanged.emit(None)

    def system(self, name: str, element: Callable[[str], LensElement]) -> LensSystem:
        """The lenses as typed, catalogue parts through `element`; RetinaError naming the cell
        that is not a number or the part that is not in the catalogue."""
        lenses, gaps = [], []
        for row in range(self.rowCount()):
            values = []
            for column in (1, 2, 3):
                text = self.item(row, column).text() if self.item(row, column) else ""
                try:
                    values.append(float(text))
                except ValueError:
                    raise RetinaError(
                        f"{name} lens {row + 1}: {self.COLUMNS[column]} {text!r} is not a number"
                    ) from None
            part = self.item(row, 0).text().strip() if self.item(row, 0) else ""
            try:
                lenses.append(element(part) if part else LensElement(values[0], values[1]))
            except RetinaError as error:
                raise RetinaError(f"{name} lens {row + 1}: {error}") from None
            gaps.append(values[2])
        return LensSystem(tuple(lenses), tuple(gaps[:-1]))


class LensPanel(Panel):
    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.design: FacilityConfig | None = None
        self.report: DesignReport | None = None
        self.base_report: DesignReport | None = None  # camera at the least-vignetting distance
        self.pupil = gauss_pupil()  # the pupil quadrature of the focus fit and the RMS table
        self.drawn_pupil = hexapolar(12)  # the rays the spot diagrams draw
        self.catalog = None
        self.extra_lenses = LensCatalog({}, {})  # lenses from vendor files the user added
        self.lens_files: list[str] = []
        self.screen_height_mm = SCREEN_HEIGHT_MM
        self.screen_width_mm: float | None = None
        self.coverage_margin_mm = 0.0  # the bench design's (hardware.coverage); 0: exact fill
        self.kept_design: FacilityDesign | None = None  # the design file or search result shown
        # what the lens lists held before each replacement (a design file, a picked design)
        self.undo_stack: list[tuple[FacilityConfig, str, FacilityDesign | None]] = []
        self.loaded_file = NO_DESIGN  # the bundled design file the lens lists show
        self.bench_optics = None  # the optics of the bench the lists were last started from
        self.search_dialog: DesignSearchDialog | None = None
        self.tolerance_dialog: ToleranceDialog | None = None
        self._updating = False

        self.relay_table = LensTable()
        self.collimator_table = LensTable()
        self.catalog_parts = QComboBox()
        self.catalog_parts.setEditable(True)
        self.catalog_parts.setPlaceholderText("lens catalogue loading…")
        systems = QGroupBox("Lens systems (light order: screen → camera)")
        systems_layout = QVBoxLayout(systems)
        for title, table in (("Relay", self.relay_table), ("Collimator", self.collimator_table)):
            header = QHBoxLayout()
            header.addWidget(QLabel(f"<b>{title}</b>"), 1)
            for text, slot in (
                ("Add lens", lambda _c=False, t=table: t.add_lens(LensElement(100.0, INCH_MM))),
                ("Add from catalogue", lambda _c=False, t=table: self.add_catalog_lens(t)),
                ("Remove", lambda _c=False, t=table: t.remove_selected()),
            ):
                button = QPushButton(text)
                button.clicked.connect(slot)
                header.addWidget(button)
            systems_layout.addLayout(header)
            systems_layout.addWidget(table)
        catalogue_row = QHBoxLayout()
        catalogue_row.addWidget(QLabel("catalogue part"))
        catalogue_row.addWidget(self.catalog_parts, 1)
        lens_file_button = QPushButton("Add lens file…")
        lens_file_button.setToolTip(
            "read vendor lens files (Zemax .zmx lens, .zmf catalogue, or catalogue .json) into "
            "the catalogue"
        )
        lens_file_button.clicked.connect(self.choose_lens_files)
        catalogue_row.addWidget(lens_file_button)
        systems_layout.addLayout(catalogue_row)
        self.design_file = QComboBox()
        self.design_file.addItems([NO_DESIGN, *sorted(p.stem for p in DESIGN_DIR.glob("*.toml"))])
        design_row = QHBoxLayout()
        design_row.addWidget(QLabel("design file"))
        design_row.addWidget(self.design_file, 1)
        open_button = QPushButton("Open…")
        open_button.setToolTip("load a design file (TOML) from anywhere, e.g. a saved search")
        open_button.clicked.connect(self.choose_design_file)
        design_row.addWidget(open_button)
        self.search_button = QPushButton("Design search…")
        self.search_button.clicked.connect(self.open_design_search)
        design_row.addWidget(self.search_button)
        self.tolerance_button = QPushButton("Tolerances…")
        self.tolerance_button.setToolTip(
            "Monte Carlo tolerance analysis of this design with this camera: the calibration "
            "residual and compensated accuracy its mounting tolerances lead to"
        )
        self.tolerance_button.clicked.connect(self.open_tolerance_analysis)
        design_row.addWidget(self.tolerance_button)
        self.undo_button = QPushButton("Undo")
        self.undo_button.setEnabled(False)
        self.undo_button.clicked.connect(self.undo)
        design_row.addWidget(self.undo_button)
        systems_layout.addLayout(design_row)

        self.camera_preset = QComboBox()
        self.camera_preset.addItems([*shipped_names("cameras"), CUSTOM])
        self.camera_focal = spin_box(25.0, 1, 2000, " mm", 2)
        self.camera_sensor = spin_box(5.3, 0.5, 100, " mm", 3)
        self.camera_pitch = spin_box(3.45, 0.5, 50, " µm", 2)
        self.camera_fnumber = spin_box(2.8, 0.5, 32, "", 2)
        # the bench design's margin (hardware.coverage: the mounting tolerance budget), 0 the
        # paper's exact fill
        self.coverage_margin = spin_box(0.0, 0.0, 20.0, " mm", 2)
        self.coverage_margin.setToolTip(
            "how far the screen's image overfills the sensor on each side (mm on the screen); a "
            "bench's design keeps the worst case of the mounting tolerance budget"
        )
        camera_box = QGroupBox("Camera")
        camera_form = QFormLayout(camera_box)
        camera_form.addRow("preset", self.camera_preset)
        camera_form.addRow("focal length", self.camera_focal)
        camera_form.addRow("sensor short side", self.camera_sensor)
        camera_form.addRow("pixel pitch", self.camera_pitch)
        camera_form.addRow("F#", self.camera_fnumber)
        camera_form.addRow("coverage margin", self.coverage_margin)

        left = QVBoxLayout()
        left.addWidget(systems)
        left.addWidget(camera_box)
        left.addStretch(1)

        self.results = QLabel()
        self.results.setTextFormat(Qt.TextFormat.RichText)
        self.results.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.results.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        self.verdict = QLabel()
        self.verdict.setWordWrap(True)  # its coverage line is long

        self.schematic = pg.PlotWidget(background="w", title="Paraxial layout (to scale)")
        self.schematic.setLabel("bottom", "rail position", units="mm")
        self.schematic.setLabel("left", "height", units="mm")
        self.schematic.setAspectLocked(False)
        self.schematic.setMinimumHeight(260)
        self.envelope_plot = pg.PlotWidget(background="w", title="Camera envelope: L%max")
        self.envelope_plot.setLabel("bottom", "sensor diagonal", units="mm")
        self.envelope_plot.setLabel("left", "camera focal length", units="mm")
        self.envelope_image = pg.ImageItem(axisOrder="row-major")
        self.envelope_plot.addItem(self.envelope_image)
        self.envelope_bar = pg.ColorBarItem(
            values=(0, 100), colorMap=pg.colormap.get("viridis"), label="L%max (%)"
        )
        self.envelope_bar.setImageItem(
            self.envelope_image, insert_in=self.envelope_plot.getPlotItem()
        )
        self.envelope_marker = pg.ScatterPlotItem(
            size=14, symbol="+", pen=pg.mkPen((220, 0, 0), width=3)
        )
        self.envelope_plot.addItem(self.envelope_marker)
        for index, (name, diagonal) in enumerate(sensor_diagonals_mm().items()):
            line = pg.InfiniteLine(
                diagonal,
                angle=90,
                pen=pg.mkPen((90, 90, 90), style=Qt.PenStyle.DashLine),
                label=name,
                labelOpts={"position": 0.97 - 0.05 * (index % 3), "color": (60, 60, 60)},
            )
            self.envelope_plot.addItem(line)

        results_row = QHBoxLayout()
        results_row.addWidget(self.results, 1)
        self.spots_plot = pg.PlotWidget(background="w", title="Spot diagrams (ray traced)")
        self.spots_plot.setLabel("bottom", "spot, offset per screen height", units="µm")
        self.spots_plot.setLabel("left", "µm")
        self.spots_plot.setAspectLocked(True)
        self.spots_label = QLabel("ray tracing needs a catalogue part for every lens")
        self.spots_label.setWordWrap(True)
        self.camera_placement = QComboBox()
        self.camera_placement.addItems(list(CAMERA_PLACEMENTS))
        self.camera_placement.setToolTip(
            "least vignetting: the camera pupil at the vignetting model's s_cam; best focus: the "
            "tracer fits the pupil distance inside the vignetting limit (smallest worst spot) "
            "and moves the camera stage target (slow)"
        )
        placement_row = QHBoxLayout()
        placement_row.addWidget(QLabel("camera placement"))
        placement_row.addWidget(self.camera_placement, 1)
        spots_box = QVBoxLayout()
        spots_box.addLayout(placement_row)
        spots_box.addWidget(self.spots_plot, 1)
        spots_box.addWidget(self.spots_label)
        lower = QHBoxLayout()
        lower.addLayout(spots_box, 3)
        lower.addWidget(self.envelope_plot, 2)
        plots = QVBoxLayout()
        plots.addWidget(self.schematic, 1)
        plots.addLayout(lower, 1)
        right = QVBoxLayout()
        right.addWidget(self.verdict)
        right.addLayout(results_row)
        right.addLayout(plots, 1)
        row = QHBoxLayout()
        row.addLayout(left)
        row.addLayout(right, 1)
        self.content.addLayout(row)

        for table in (self.relay_table, self.collimator_table):
            table.itemChanged.connect(lambda item, t=table: self._on_lens_edited(t, item))
        self.camera_preset.currentTextChanged.connect(self._on_preset)
        self.design_file.textActivated.connect(self.load_design_file)  # choosing it again reloads
        self.camera_placement.currentTextChanged.connect(self._on_placement)
        for box in (self.camera_focal, self.camera_sensor, self.camera_pitch, self.camera_fnumber):
            box.valueChanged.connect(self._on_camera_edited)
        self.coverage_margin.valueChanged.connect(self._on_margin_edited)
        workbench.focal_lengths_picked.connect(self.set_focal_lengths)
        workbench.bench_changed.connect(self.follow_bench)

        self.tasks.submit(
            "lens catalogue", lambda _progress: self._load_catalog(), self._show_catalog
        )
        self.load_bench_design()

    # -- inputs ----------------------------------------------------------------------------------

    def set_design(self, design: FacilityConfig) -> None:
        self._updating = True
        self.relay_table.set_system(design.relay)
        self.collimator_table.set_system(design.collimator)
        self.set_camera(design.camera)
        self._updating = False
        self.recompute()

    def follow_bench(self, bench: Bench | None) -> None:
        """Start from a newly connected bench's optics; a disconnect, or a reconnect to the same
        optics (a self-test, Bench ▸ Connect again), keeps the lens lists as the user left them."""
        if bench is None or (self.bench_optics is not None and bench.optics == self.bench_optics):
            return
        self.load_bench_design()

    def load_bench_design(self) -> None:
        """Start from the bench's declared optics, or the paper's final design without a bench."""
        bench = self.workbench.bench
        self.show_design_file(NO_DESIGN)
        self.bench_optics = bench.optics if bench is not None else None
        if bench is not None:
            design = bench_config(bench)
            self.screen_height_mm = design.screen_height_mm
            self.screen_width_mm = design.screen_width_mm
            self._set_margin(design.coverage_margin_mm)
            self.set_design(design)
            return
        self.screen_height_mm, self.screen_width_mm = SCREEN_HEIGHT_MM, None
        self._set_margin(0.0)
        self.set_design(
            FacilityConfig(
                LensSystem.single(PAPER_DESIGN[0], INCH_MM),
                LensSystem.single(PAPER_DESIGN[1], INCH_MM),
                camera_from_preset(DEFAULT_CAMERA),
            )
        )

    def _set_margin(self, margin_mm: float) -> None:
        """The margin as given (the box shows it rounded)."""
        self.coverage_margin_mm = float(margin_mm)
        self.coverage_margin.blockSignals(True)
        self.coverage_margin.setValue(margin_mm)
        self.coverage_margin.blockSignals(False)

    def _on_margin_edited(self, value: float) -> None:
        self.coverage_margin_mm = float(value)
        self.recompute()

    def remember(self, replaced_by: str) -> None:
        """Keep what the lens lists hold before `replaced_by` replaces it (Undo brings it back);
        the design file box no longer names a file the lists do not show."""
        if self.design is not None:
            self.undo_stack = [
                *self.undo_stack[-UNDO_DEPTH + 1 :],
                (self.design, self.loaded_file, self.kept_design),
            ]
            self.undo_button.setEnabled(True)
            self.undo_button.setToolTip(f"back to the lenses before {replaced_by}")
        self.show_design_file(NO_DESIGN)

    def show_design_file(self, name: str) -> None:
        """The design file box names what the lens lists show."""
        self.loaded_file = name
        with QSignalBlocker(self.design_file):
            self.design_file.setCurrentText(name)

    def undo(self) -> None:
        """The lens lists as they were before the last replacement."""
        if not self.undo_stack:
            return
        config, name, kept = self.undo_stack.pop()
        self.undo_button.setEnabled(bool(self.undo_stack))
        self.kept_design = kept
        self.show_design_file(name)
        self.set_design(config)

    def set_focal_lengths(self, relay_focal_mm: float, collimator_focal_mm: float) -> None:
        """A design picked on the feasibility map: single lenses of those focal lengths."""
        self.remember("the design picked on the feasibility map")
        self.kept_design = None
        current = self.design
        radius_r = current.relay.radius_mm if current and current.has_relay else INCH_MM
        radius_c = current.collimator.radius_mm if current else INCH_MM
        self._updating = True
        self.relay_table.set_system(LensSystem.single(relay_focal_mm, radius_r))
        self.collimator_table.set_system(LensSystem.single(collimator_focal_mm, radius_c))
        self._updating = False
        self.recompute()

    def set_camera(self, camera: CameraSpec) -> None:
        updating, self._updating = self._updating, True
        boxes = (self.camera_focal, self.camera_sensor, self.camera_pitch, self.camera_fnumber)
        for box in boxes:
            box.blockSignals(True)
        self.camera_focal.setValue(camera.focal_mm)
        self.camera_sensor.setValue(camera.sensor_height_mm)
        self.camera_pitch.setValue(camera.pixel_pitch_mm * 1000)
        self.camera_fnumber.setValue(camera.f_number)
        for box in boxes:
            box.blockSignals(False)
        self.camera_preset.blockSignals(True)
        index = self.camera_preset.findText(camera.name)
        self.camera_preset.setCurrentIndex(index if index >= 0 else self.camera_preset.count() - 1)
        self.camera_preset.blockSignals(False)
        self._updating = updating

    def camera(self) -> CameraSpec:
        name = self.camera_preset.currentText()
        return CameraSpec(
            name=name,
            focal_mm=self.camera_focal.value(),
            sensor_height_mm=self.camera_sensor.value(),
            pixel_pitch_mm=self.camera_pitch.value() / 1000,
            f_number=self.camera_fnumber.value(),
            # a preset's sensor width; a custom camera's coverage counts its short side only
            sensor_width_mm=None if name == CUSTOM else camera_from_preset(name).sensor_width_mm,
        )

    def _on_preset(self, name: str) -> None:
        if name != CUSTOM:
            self.set_camera(camera_from_preset(name))
            self.recompute()

    def _on_camera_edited(self) -> None:
        self.camera_preset.blockSignals(True)
        self.camera_preset.setCurrentText(CUSTOM)
        self.camera_preset.blockSignals(False)
        self.recompute()

    def _load_catalog(self) -> LensCatalog:
        return bundled_catalog()

    def _show_catalog(self, catalog: LensCatalog) -> None:
        self.catalog = catalog.merged(self.extra_lenses)
        self.catalog_parts.clear()
        self.catalog_parts.addItems(self.catalog.parts())
        self.catalog_parts.setCurrentIndex(-1)
        self.catalog_parts.lineEdit().setPlaceholderText(
            f"{len(self.catalog.lenses)} catalogue lenses"
        )
        if self.search_dialog is not None and not self.search_dialog.tasks.is_busy():
            self.search_dialog.deleteLater()  # the next one lists the new catalogue
            self.search_dialog = None

    def choose_lens_files(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(
            self, "Add vendor lens files", "", "Lens files (*.zmx *.zmf *.json)"
        )
        if paths:
            self.add_lens_files(paths)

    def add_lens_files(self, paths: list[str]) -> None:
        """Read vendor lens files in the worker and add their lenses to the catalogue (a bad file
        is reported in the banner and adds nothing)."""
        paths = [str(p) for p in paths]
        self.tasks.submit(
            "lens files",
            lambda _progress: read_lens_files(paths),
            lambda added: self._add_lenses(paths, added),
        )

    def _add_lenses(self, paths: list[str], added: LensCatalog) -> None:
        names = ", ".join(Path(p).name for p in paths)
        if not added.lenses:
            self.banner.show_message(f"No lenses in {names}.")
            return
        self.extra_lenses = self.extra_lenses.merged(added)
        self.lens_files = list(dict.fromkeys([*self.lens_files, *paths]))
        if self.catalog is not None:
            self._show_catalog(self.catalog)
        parts = sorted(added.lenses)
        shown = ", ".join(parts[:4]) + (f" and {len(parts) - 4} more" if len(parts) > 4 else "")
        self.banner.show_message(f"Added {len(parts)} lenses from {names}: {shown}.")

    def catalog_lens(self, part: str) -> LensElement:
        """A catalogue part as a lens element: its prescription's EFL and clear radius."""
        return catalog_element(part, self.catalog or bundled_catalog().merged(self.extra_lenses))

    def load_design_file(self, name: str) -> None:
        """Fill both systems from a design file of resources/designs (catalogue parts)."""
        if name == NO_DESIGN:
            return
        try:
            design = load_design(DESIGN_DIR / f"{name}.toml")
        except (ValueError, OSError) as error:
            self.banner.show_error(error)
            self.show_design_file(self.loaded_file)  # the lists still show it
            return
        self.use_design(design, name)

    def select_design_file(self, name: str) -> None:
        """Load a bundled design as choosing it in the design file box does."""
        with QSignalBlocker(self.design_file):
            self.design_file.setCurrentText(name)
        self.load_design_file(name)

    def choose_design_file(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open design file", "", "Design files (*.toml)")
        if path:
            self.open_design_file(path)

    def open_design_file(self, path: str | Path) -> None:
        """Fill both systems from a design file anywhere (a bad file is named in the banner)."""
        try:
            design = load_design(path)
        except (ValueError, OSError) as error:
            self.banner.show_error(error)
            return
        self._on_design_chosen(design)

    def use_design(self, design: FacilityDesign, file_name: str = NO_DESIGN) -> None:
        """Fill both systems from `design` and keep it (its notes seed the focus fit); the design
        file box names `file_name`, the bundled design shown (none for another file or a search
        result)."""
        try:
            config = config_from_design(design, self.camera(), self.catalog)
        except (ValueError, OSError) as error:
            self.banner.show_error(error)
            self.show_design_file(self.loaded_file)  # the lists still show it
            return
        self.remember(f"design {design.name!r}")
        self.show_design_file(file_name)
        self.kept_design = design
        self._updating = True
        self.relay_table.set_system(config.relay)
        self.collimator_table.set_system(config.collimator)
        self._updating = False
        self.recompute()

    def open_design_search(self) -> None:
        """Show the design search dialog over the loaded catalogue."""
        if self.catalog is None:
            self.banner.show_message(
                "The lens catalogue is still loading; open the design search once it is loaded."
            )
            return
        if self.search_dialog is None:
            self.search_dialog = DesignSearchDialog(self.catalog, self)
            self.search_dialog.design_chosen.connect(self._on_design_chosen)
        self.search_dialog.show()
        self.search_dialog.raise_()

    def open_tolerance_analysis(self) -> None:
        """A tolerance analysis of the configured design (catalogue parts) with its camera."""
        config = self.design
        if config is None or not (config.relay.all_catalogue and config.collimator.all_catalogue):
            self.banner.show_message(
                "The tolerance analysis traces real lenses: give every lens of the relay and "
                "the collimator as a catalogue part (or load a design file)."
            )
            return
        traced = config.traced_design(self.kept_design.name if self.kept_design else "design")
        kept = self.kept_design
        if kept is not None and same_groups(kept, traced):  # its mounts
            traced = replace(traced, relay=kept.relay, collimator=kept.collimator)
        if self.tolerance_dialog is not None:
            self.tolerance_dialog.shutdown()
        self.tolerance_dialog = ToleranceDialog(traced, config.camera.focal_mm, self)
        self.tolerance_dialog.show()

    def _on_design_chosen(self, design: FacilityDesign) -> None:
        self.use_design(design)  # a search result or a file from elsewhere: no bundled name

    def add_catalog_lens(self, table: LensTable) -> None:
        part = self.catalog_parts.currentText().strip()
        if not part:
            self.banner.show_message("Choose a catalogue part first.")
            return
        try:
            table.add_lens(self.catalog_lens(part))
        except RetinaError as error:
            self.banner.show_error(error)

    # -- results ---------------------------------------------------------------------------------

    def _on_lens_edited(self, table: LensTable, item: QTableWidgetItem | None) -> None:
        if item is not None and item.column() == 0:
            table.refresh_part(item.row(), self.catalog_lens)
        if not self._updating:  # edited by hand: the lists are no longer the design file
            self.show_design_file(NO_DESIGN)
        self.recompute()

    def recompute(self) -> None:
        if self._updating:
            return
        try:
            design = FacilityConfig(
                relay=self.relay_table.system("relay", self.catalog_lens),
                collimator=self.collimator_table.system("collimator", self.catalog_lens),
                camera=self.camera(),
                screen_height_mm=self.screen_height_mm,
                coverage_margin_mm=self.coverage_margin_mm,
                screen_width_mm=self.screen_width_mm,
            )
            report = evaluate(design, self.catalog)
        except ValueError as error:
            self.banner.show_error(error)
            self.verdict.setText("<b style='color:#b00'>design not valid</b>")
            return
        self.banner.hide()
        self.design, self.base_report = design, report
        self.publish(report)
        self.trace_spots(design)
        if design.has_relay:
            f_r, f_c = float(report.relay.focal_mm), float(report.collimator.focal_mm)
            camera = design.camera
            self.tasks.submit(
                "camera envelope",
                lambda _progress: camera_envelope(
                    f_r,
                    f_c,
                    ENVELOPE_FOCAL_MM,
                    ENVELOPE_DIAGONAL_MM,
                    camera.f_number,
                    design.limits,
                ),
                lambda envelope: self.show_envelope(envelope, camera),
                key="envelope",
            )

    def publish(self, report: DesignReport) -> None:
        """Show the report and make it the workbench's design (the alignment's stage targets)."""
        self.report = report
        self.results.setText(results_html(self.design, report))
        self.verdict.setText(verdict_html(report))
        draw_schematic(self.schematic, self.design, report, self.catalog)
        self.workbench.set_design((self.design, report))
        self.workbench.record(
            "design",
            stage_targets_mm=report.stage_targets_mm,
            lens_usage_pct=report.lens_usage_pct,
            violations=report.violations,
            camera_shift_mm=report.camera_shift_mm,
        )

    def _on_placement(self, _name: str) -> None:
        if self.design is not None and self.base_report is not None:
            self.publish(self.base_report)  # until the new placement's fit arrives
            self.trace_spots(self.design)

    def trace_spots(self, design: FacilityConfig) -> None:
        """Ray-trace the spot diagrams in a worker when every lens is a catalogue part."""
        if not (design.relay.all_catalogue and design.collimator.all_catalogue):
            self.spots_plot.clear()
            self.spots_label.setText("ray tracing needs a catalogue part for every lens")
            return
        traced = design.traced_design()
        kept = self.kept_design
        if kept is not None and same_groups(kept, traced):  # its mounts and the search's seed
            traced = replace(traced, relay=kept.relay, collimator=kept.collimator, notes=kept.notes)
        camera = design.camera
        catalog = self.catalog
        placement, criterion = CAMERA_PLACEMENTS[self.camera_placement.currentText()]
        pupil, drawn = self.pupil, self.drawn_pupil

        def trace(progress):
            task = "focusing the screen" if placement == "vignetting" else "fitting the camera"
            progress(0.1, task)

            def placements(count: int) -> None:  # cancelling raises here
                progress(0.1 + 0.6 * count / (count + 60), f"{task}: {count} placements traced")

            model = focus_facility(
                traced,
                camera.focal_mm,
                camera.f_number,
                catalog,
                pupil=pupil,
                camera=placement,
                criterion=criterion,
                on_trace=placements,
            )
            progress(0.7, "spot diagrams")
            spots = facility_spots(model, pupil=drawn)
            rows = spot_table(model, pupil=pupil)
            return spots, rows, model.screen_shift_mm, model.camera_shift_mm

        self.spots_label.setText("ray tracing…")
        self.tasks.submit("ray trace", trace, self.show_spots, key="trace")

    def show_spots(self, result) -> None:
        spots, rows, focus_shift_mm, camera_shift_mm = result
        if self.base_report is not None:  # the stage targets of the traced placement
            placed = self.base_report
            if camera_shift_mm != placed.camera_shift_mm:
                placed = with_camera_shift(self.design, placed, camera_shift_mm)
            self.publish(with_focus_shift(placed, focus_shift_mm))
        note = (
            f"; camera pupil moved {camera_shift_mm:+.2f} mm from the least-vignetting s_cam"
            if camera_shift_mm
            else ""
        )
        draw_spots(self.spots_plot, spots, rows)
        worst = max(row["rms_um"] for row in rows)
        clipped = [row for row in rows if row["vignetted_fraction"] > 0]
        warning = (
            "<br><b style='color:#b00'>the camera's rays are clipped at the lenses' clear "
            "apertures or mounts: "
            + ", ".join(
                f"{100 * row['vignetted_fraction']:.1f} % of the pupil lost at "
                f"{row['screen_mm']:g} mm"
                for row in clipped
            )
            + "</b>"
            if clipped
            else ""
        )
        self.spots_label.setText(
            "RMS radius by screen height: "
            + ", ".join(f"{row['screen_mm']:g} mm {row['rms_um']:.1f} µm" for row in rows)
            + f" (worst {worst:.1f} µm; screen focused by {focus_shift_mm:+.2f} mm{note})"
            + warning
        )

    def show_envelope(self, envelope, camera: CameraSpec) -> None:
        usage = np.where(envelope.classes == 0, envelope.lens_usage_pct, np.nan)
        self.envelope_image.setImage(usage, levels=(0, 100))
        d, f = envelope.sensor_diagonal_mm, envelope.camera_focal_mm
        step_d, step_f = d[1] - d[0], f[1] - f[0]
        self.envelope_image.setRect(
            d[0] - step_d / 2, f[0] - step_f / 2, d[-1] - d[0] + step_d, f[-1] - f[0] + step_f
        )
        aspect = self.camera_aspect()
        diagonal = camera.sensor_height_mm * np.hypot(1.0, aspect)
        self.envelope_marker.setData([diagonal], [camera.focal_mm])

    def camera_aspect(self) -> float:
        """Sensor width / height of the chosen preset (4:3 for a custom camera)."""
        name = self.camera_preset.currentText()
        if name == CUSTOM:
            return 4 / 3
        preset = load_camera_preset(name)
        return preset.width / preset.height

    # -- session and screenshot ------------------------------------------------------------------

    def populate(self) -> None:
        self.camera_placement.setCurrentText("best focus")
        self.select_design_file("retina-final")

    def shutdown(self) -> None:
        for dialog in (self.search_dialog, self.tolerance_dialog):
            if dialog is not None:
                dialog.shutdown()
        super().shutdown()

    def session_state(self) -> dict[str, Any]:
        if self.design is None:
            return {}

        def system(s: LensSystem) -> dict:
            return {
                "lenses": [[lens.part, lens.focal_mm, lens.radius_mm] for lens in s.lenses],
                "gaps_mm": list(s.gaps_mm),
            }

        camera = self.design.camera
        return {
            "lens_files": list(self.lens_files),
            "camera_placement": self.camera_placement.currentText(),
            "relay": system(self.design.relay),
            "collimator": system(self.design.collimator),
            "camera": [
                camera.name,
                camera.focal_mm,
                camera.sensor_height_mm,
                camera.pixel_pitch_mm,
                camera.f_number,
            ],
        }

    def restore_session(self, state: dict[str, Any]) -> None:
        files = [str(p) for p in state.get("lens_files", [])]
        if files:
            try:  # before the lens lists, which may name their parts
                self._add_lenses(files, read_lens_files(files))
            except RetinaError as error:
                self.banner.show_message(f"The session's lens files are unreadable: {error}")
        try:
            systems = [
                LensSystem(
                    tuple(
                        self.catalog_lens(str(p)) if p else LensElement(float(f), float(r))
                        for p, f, r in state[key]["lenses"]
                    ),
                    tuple(float(g) for g in state[key]["gaps_mm"]),
                )
                for key in ("relay", "collimator")
            ]
            name, focal, sensor, pitch, f_number = state["camera"]
            camera = CameraSpec(
                str(name), float(focal), float(sensor), float(pitch), float(f_number)
            )
        except (KeyError, TypeError, ValueError) as error:
            self.banner.show_message(
                f"The session's lens configuration was unreadable ({error}); kept the current one."
            )
            return
        placement = state.get("camera_placement", self.camera_placement.currentText())
        if placement in CAMERA_PLACEMENTS:
            self.camera_placement.blockSignals(True)
            self.camera_placement.setCurrentText(placement)
            self.camera_placement.blockSignals(False)
        self.set_design(
            FacilityConfig(
                systems[0],
                systems[1],
                camera,
                screen_height_mm=self.screen_height_mm,
                coverage_margin_mm=self.coverage_margin_mm,
                screen_width_mm=self.screen_width_mm,
            )
        )


register_panel("lenses", "Lens configuration", LensPanel)
