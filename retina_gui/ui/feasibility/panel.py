"""Feasibility panel: the class map of (f_r, f_c) in the paper's colours (section 4.2).

Inputs change -> a debounced recomputation in a worker (a newer request supersedes an older one);
hovering reads out (f_r, f_c) and the class; a click chooses a design on the map, a double click
(or Use in lens configuration) takes it to the lens configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtWidgets import (
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import (
    INCH_MM,
    DesignClass,
    FacilityLimits,
    FeasibilityMap,
    feasibility_map,
    fov_range_deg,
)
from retina_gui.core.preliminary.paraxial import SCREEN_HEIGHT_MM
from retina_gui.ui.common.widgets import spin_box
from retina_gui.ui.common.workers import Progress, debouncer
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

# The paper's colours: gap classes black and brown, length red, vignetting blue, feasible white.
CLASS_COLOURS: dict[DesignClass, tuple[int, int, int]] = {
    DesignClass.FEASIBLE: (255, 255, 255),
    DesignClass.GAP_SCREEN_RELAY: (0, 0, 0),
    DesignClass.GAP_RELAY_COLLIMATOR: (139, 69, 19),
    DesignClass.LENGTH: (214, 39, 40),
    DesignClass.VIGNETTING: (31, 119, 180),
}
CLASS_TEXT: dict[DesignClass, str] = {
    DesignClass.FEASIBLE: "feasible",
    DesignClass.GAP_SCREEN_RELAY: "gap screen-relay",
    DesignClass.GAP_RELAY_COLLIMATOR: "gap relay-collimator",
    DesignClass.LENGTH: "rail length",
    DesignClass.VIGNETTING: "vignetting",
}
LOOKUP_TABLE = np.array([CLASS_COLOURS[c] for c in DesignClass], dtype=np.ubyte)
STRIPS = 8  # the map is computed in strips of f_r so it can report progress and be cancelled
DEBOUNCE_MS = 250
PAPER_DESIGN_MM = (82.8, 86.8)  # final design f_r, f_c (section 4.3)


def share_text(percent: float) -> str:
    """A class's share of the map: whole percents, one decimal below 10 %, "<0.1%" for a trace,
    so a small feasible region never reads 0 %."""
    if percent == 0:
        return "0%"
    if percent < 0.1:
        return "<0.1%"
    return f"{percent:.1f}%" if percent < 10 else f"{percent:.0f}%"


@dataclass(frozen=True)
class MapRequest:
    relay_focal_mm: np.ndarray
    collimator_focal_mm: np.ndarray
    fov_deg: np.ndarray
    limits: FacilityLimits


def compute_map(request: MapRequest, progress: Progress) -> FeasibilityMap:
    """The feasibility map, strip by strip of relay focal lengths (cancellable between strips)."""
    parts = []
    for index, rows in enumerate(np.array_split(request.relay_focal_mm, STRIPS)):
        progress(index / STRIPS, f"f_r {rows[0]:.0f}-{rows[-1]:.0f} mm")
        parts.append(
            feasibility_map(rows, request.collimator_focal_mm, request.fov_deg, request.limits)
        )
    progress(1.0, "done")
    return FeasibilityMap(
        request.relay_focal_mm,
        request.collimator_focal_mm,
        request.fov_deg,
        request.limits,
        np.concatenate([part.classes for part in parts], axis=0),
    )


class FeasibilityPanel(Panel):
    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.map: FeasibilityMap | None = None
        self.picked: tuple[float, float] | None = None

        self.inputs = {
            "relay_radius_mm": spin_box(INCH_MM, 1, 200, " mm", 2),
            "collimator_radius_mm": spin_box(INCH_MM, 1, 200, " mm", 2),
            "pupil_mm": spin_box(10.0, 0.5, 100, " mm"),
            "rail_max_mm": spin_box(850.0, 50, 5000, " mm", 0),
            "min_gap_mm": spin_box(100.0, 1, 1000, " mm", 0),
            "fov_min_deg": spin_box(4.0, 0.1, 170, " °", 2),
            "fov_max_deg": spin_box(22.0, 0.1, 170, " °", 2),
            "fr_min_mm": spin_box(20.0, 1, 5000, " mm", 0),
            "fr_max_mm": spin_box(200.0, 1, 5000, " mm", 0),
            "fc_min_mm": spin_box(20.0, 1, 5000, " mm", 0),
            "fc_max_mm": spin_box(250.0, 1, 5000, " mm", 0),
        }
        self.grid_size = QSpinBox()
        self.grid_size.setRange(10, 600)
        self.grid_size.setValue(150)
        self.grid_size.setKeyboardTracking(False)
        labels = {
            "relay_radius_mm": "relay radius R_r",
            "collimator_radius_mm": "collimator radius R_c",
            "pupil_mm": "camera pupil d_cam",
            "rail_max_mm": "rail length s_sc max",
            "min_gap_mm": "minimum gap s_min",
            "fov_min_deg": "FoV from",
            "fov_max_deg": "FoV to",
            "fr_min_mm": "f_r from",
            "fr_max_mm": "f_r to",
            "fc_min_mm": "f_c from",
            "fc_max_mm": "f_c to",
        }
        form = QFormLayout()
        for key, box in self.inputs.items():
            form.addRow(labels[key], box)
        form.addRow("grid size", self.grid_size)
        inputs_box = QGroupBox("Facility and search range")
        inputs_box.setLayout(form)

        self.plot = pg.PlotWidget(background="w")
        self.plot.setLabel("bottom", "relay focal length f_r", units="mm")
        self.plot.setLabel("left", "collimator focal length f_c", units="mm")
        self.plot.getPlotItem().getViewBox().setMouseEnabled(x=False, y=False)
        self.image = pg.ImageItem(axisOrder="col-major")
        self.image.setLookupTable(LOOKUP_TABLE)
        self.plot.addItem(self.image)
        self.marker = pg.ScatterPlotItem(
            size=14, symbol="+", pen=pg.mkPen((0, 160, 0), width=3), brush=None
        )
        self.plot.addItem(self.marker)
        self.readout = QLabel(
            "hover over the map to read (f_r, f_c); click to choose a design, double-click (or "
            "Use in lens configuration) to take it to the lens configuration"
        )
        self.readout.setWordWrap(True)
        self.legend = QLabel()
        self.legend.setTextFormat(Qt.TextFormat.RichText)
        self.pick_label = QLabel("no design chosen")
        self.use_button = QPushButton("Use in lens configuration")
        self.use_button.setToolTip("replace the lens configuration's lenses (Undo there restores)")
        self.use_button.setEnabled(False)
        self.use_button.clicked.connect(self.use_chosen)
        self.chosen: tuple[float, float] | None = None  # clicked, not yet used

        right = QVBoxLayout()
        right.addWidget(self.plot, 1)
        right.addWidget(self.legend)
        right.addWidget(self.readout)
        pick_row = QHBoxLayout()
        pick_row.addWidget(self.pick_label, 1)
        pick_row.addWidget(self.use_button)
        right.addLayout(pick_row)
        row = QHBoxLayout()
        row.addWidget(inputs_box)
        row.addLayout(right, 1)
        self.content.addLayout(row)

        self._debounce = debouncer(self, DEBOUNCE_MS, self.recompute)
        workbench.bench_changed.connect(lambda _bench: self._debounce.start())
        for box in (*self.inputs.values(), self.grid_size):
            box.valueChanged.connect(lambda _value: self._debounce.start())
        scene = self.plot.scene()
        scene.sigMouseMoved.connect(self._on_mouse_moved)
        scene.sigMouseClicked.connect(self._on_mouse_clicked)
        self._show_legend()
        self._debounce.start()

    # -- computing -------------------------------------------------------------------------------

    def request(self) -> MapRequest:
        """The map the inputs ask for; RetinaError on impossible inputs."""
        v = {key: box.value() for key, box in self.inputs.items()}
        n = self.grid_size.value()
        bench = self.workbench.bench
        display = bench.display if bench is not None else None
        limits = FacilityLimits(
            screen_height_mm=display.height * display.pixel_pitch_mm
            if display
            else SCREEN_HEIGHT_MM,
            relay_radius_mm=v["relay_radius_mm"],
            collimator_radius_mm=v["collimator_radius_mm"],
            pupil_mm=v["pupil_mm"],
            rail_max_mm=v["rail_max_mm"],
            min_gap_mm=v["min_gap_mm"],
        )
        for low, high, name in (
            ("fr_min_mm", "fr_max_mm", "f_r"),
            ("fc_min_mm", "fc_max_mm", "f_c"),
        ):
            if v[low] >= v[high]:
                raise RetinaError(f"the {name} range is empty: set 'from' below 'to'")
        return MapRequest(
            relay_focal_mm=np.linspace(v["fr_min_mm"], v["fr_max_mm"], n),
            collimator_focal_mm=np.linspace(v["fc_min_mm"], v["fc_max_mm"], n),
            fov_deg=fov_range_deg(v["fov_min_deg"], v["fov_max_deg"]),
            limits=limits,
        )

    def recompute(self) -> None:
        self._debounce.stop()
        try:
            request = self.request()
        except ValueError as error:
            self.banner.show_error(error)
            return
        self.banner.hide()
        self.tasks.submit(
            "feasibility map",
            lambda progress: compute_map(request, progress),
            self.show_map,
            key="map",
        )

    def show_map(self, result: FeasibilityMap) -> None:
        self.map = result
        fr, fc = result.relay_focal_mm, result.collimator_focal_mm
        step_r = (fr[-1] - fr[0]) / max(len(fr) - 1, 1)
        step_c = (fc[-1] - fc[0]) / max(len(fc) - 1, 1)
        self.image.setImage(result.classes.astype(np.uint8), levels=(0, len(DesignClass) - 1))
        self.image.setRect(
            QRectF(
                fr[0] - step_r / 2,
                fc[0] - step_c / 2,
                fr[-1] - fr[0] + step_r,
                fc[-1] - fc[0] + step_c,
            )
        )
        # a little room beyond the map: the end ticks (250 mm) are drawn whole, not cut in half
        self.plot.setRange(xRange=(fr[0], fr[-1]), yRange=(fc[0], fc[-1]), padding=0.02)
        self._show_legend()
        self.workbench.record("feasibility_map", counts=result.counts())

    def _show_legend(self) -> None:
        counts = self.map.counts() if self.map is not None else {}
        total = sum(counts.values()) or 1
        items = []
        for design_class in DesignClass:
            r, g, b = CLASS_COLOURS[design_class]
            share = 100 * counts.get(design_class.label, 0) / total
            swatch = "□" if design_class is DesignClass.FEASIBLE else "■"
            colour = "#888" if design_class is DesignClass.FEASIBLE else f"rgb({r},{g},{b})"
            items.append(
                f"<span style='color:{colour}; font-size:16pt'>{swatch}</span>"
                f"&nbsp;{CLASS_TEXT[design_class]} {share_text(share)}"
            )
        self.legend.setText("&nbsp;&nbsp;&nbsp;".join(items))

    # -- hover and pick --------------------------------------------------------------------------

    def class_at(self, relay_focal_mm: float, collimator_focal_mm: float) -> DesignClass | None:
        if self.map is None:
            return None
        try:
            return self.map.class_at(relay_focal_mm, collimator_focal_mm)
        except ValueError:
            return None

    def _view_point(self, scene_pos: QPointF) -> QPointF:
        return self.plot.getPlotItem().getViewBox().mapSceneToView(scene_pos)

    def _on_mouse_moved(self, scene_pos: QPointF) -> None:
        point = self._view_point(scene_pos)
        self.show_readout(point.x(), point.y())

    def show_readout(self, relay_focal_mm: float, collimator_focal_mm: float) -> None:
        design_class = self.class_at(relay_focal_mm, collimator_focal_mm)
        where = f"f_r = {relay_focal_mm:.1f} mm, f_c = {collimator_focal_mm:.1f} mm"
        self.readout.setText(
            f"{where}: {CLASS_TEXT[design_class]}" if design_class is not None else where
        )

    def _on_mouse_clicked(self, event: Any) -> None:
        if event.button() != Qt.MouseButton.LeftButton:
            return
        point = self._view_point(event.scenePos())
        if self.choose(point.x(), point.y()) and event.double():
            self.use_chosen()

    def choose(self, relay_focal_mm: float, collimator_focal_mm: float) -> bool:
        """Mark (f_r, f_c) on the map as the candidate; nothing else changes yet."""
        design_class = self.class_at(relay_focal_mm, collimator_focal_mm)
        if design_class is None:
            return False
        self.chosen = (relay_focal_mm, collimator_focal_mm)
        self.marker.setData([relay_focal_mm], [collimator_focal_mm])
        self.pick_label.setText(
            f"chosen f_r = {relay_focal_mm:.1f} mm, f_c = {collimator_focal_mm:.1f} mm "
            f"({CLASS_TEXT[design_class]})"
        )
        self.use_button.setEnabled(True)
        return True

    def use_chosen(self) -> None:
        if self.chosen is not None:
            self.pick(*self.chosen)

    def pick(self, relay_focal_mm: float, collimator_focal_mm: float) -> None:
        """Take (f_r, f_c) to the lens configuration (which keeps an undo of what it had)."""
        if not self.choose(relay_focal_mm, collimator_focal_mm):
            return
        design_class = self.class_at(relay_focal_mm, collimator_focal_mm)
        self.picked = (relay_focal_mm, collimator_focal_mm)
        self.pick_label.setText(
            f"in the lens configuration: f_r = {relay_focal_mm:.1f} mm, f_c = "
            f"{collimator_focal_mm:.1f} mm ({CLASS_TEXT[design_class]})"
        )
        self.workbench.record(
            "design_picked",
            relay_focal_mm=relay_focal_mm,
            collimator_focal_mm=collimator_focal_mm,
            design_class=design_class.label,
        )
        self.workbench.pick_focal_lengths(relay_focal_mm, collimator_focal_mm)

    # -- session and screenshot ------------------------------------------------------------------

    def session_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {key: box.value() for key, box in self.inputs.items()}
        state["grid_size"] = self.grid_size.value()
        if self.picked is not None:
            state["picked"] = list(self.picked)
        return state

    def restore_session(self, state: dict[str, Any]) -> None:
        for key, box in self.inputs.items():
            if isinstance(state.get(key), (int, float)):
                box.setValue(float(state[key]))
        if isinstance(state.get("grid_size"), int):
            self.grid_size.setValue(state["grid_size"])

    def populate(self) -> None:
        self.recompute()
        self.tasks.idle.connect(self._pick_paper_design, Qt.ConnectionType.SingleShotConnection)

    def _pick_paper_design(self) -> None:
        self.pick(*PAPER_DESIGN_MM)


register_panel("feasibility", "Feasibility", FeasibilityPanel)
