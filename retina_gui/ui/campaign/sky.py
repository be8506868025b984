"""Sky campaigns in the campaign panel: the spec's sky settings (the ones users change most as
editors), each frame's stars not shown, and the attitude error plots."""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from hardware.base import Bench
from retina_gui.core.hil.campaign import CampaignSpec
from retina_gui.core.hil.campaign.spec import ATTITUDE_SOURCES
from retina_gui.core.hil.sky_scene import SHOWN, STAR_STATES, camera_zero_point
from retina_gui.ui.common.plots import ErrorDistributionPlot

CROSS_COLOUR, ROLL_COLOUR = (31, 119, 180), (44, 160, 44)  # ErrorDistributionPlot's first two
CROSS, ROLL = "cross-boresight", "about boresight (roll)"
EDITED = ("magnitude limit", "zero point", "attitudes")  # spec_details rows shown as editors


def sky_details(spec: CampaignSpec) -> list[tuple[str, str]]:
    """A sky spec's own settings as (label, value) rows."""
    sky, att = spec.sky, spec.attitudes
    catalogue = "Hipparcos (bundled)" if sky.catalogue == "hipparcos" else Path(sky.catalogue).name
    zero_point = (
        f"from the camera's pupil (QE {sky.qe:g})"
        if sky.zero_point_e_per_s is None
        else f"{sky.zero_point_e_per_s:.4g} e⁻/s at magnitude 0"
    )
    return [
        ("catalogue", catalogue),
        ("magnitude limit", f"{sky.magnitude_limit:g}"),
        ("epoch", f"J{sky.epoch:g}"),
        ("zero point", zero_point),
        ("doubles", f"closer than {sky.double_separation_px:g} px: one spot, not scored"),
        (
            "display brightness",
            "auto: the brightest star at one pixel's full scale"
            if sky.display_brightness is None
            else f"{sky.display_brightness:g} of full",
        ),
        ("attitudes", attitude_text(spec)),
        ("smear", f"{att.substeps} positions along each track over the exposure"),
    ]


def attitude_text(spec: CampaignSpec) -> str:
    """Where the spec's attitudes come from, in words."""
    att = spec.attitudes
    if att.source == "file":
        return f"from {Path(att.file).name}"
    if att.source == "slew":
        return slew_text(spec)
    return f"random, uniform on SO(3) from seed {spec.seed}"


def slew_text(spec: CampaignSpec) -> str:
    """The slew settings of the spec (its source 'slew')."""
    att = spec.attitudes
    start = ", ".join(f"{v:g}" for v in att.start_ra_dec_roll_deg)
    rate = ", ".join(f"{v:g}" for v in att.rate_deg_s)
    return f"slew from RA, Dec, roll ({start})° at ({rate})°/s, {att.interval_s:g} s apart"


def stars_not_shown(stars: Sequence[dict]) -> str:
    """Why a frame's catalogue stars were not shown, and the shown ones flagged, e.g.
    'not shown: 1 outside the screen, 13 outside the camera frame · flagged: 2 doubles'."""
    states = Counter(star["state"] for star in stars)
    missing = [f"{states[s]} {s}" for s in STAR_STATES if s != SHOWN and states[s]]
    doubles = sum(1 for star in stars if star["double"] and star["state"] == SHOWN)
    saturated = sum(1 for star in stars if star["saturated"])
    flags = [f"{n} {word}" for n, word in ((saturated, "saturated"), (doubles, "doubles")) if n]
    text = f"not shown: {', '.join(missing) or 'none'}"
    return text + (f" · flagged: {', '.join(flags)}" if flags else "")


class SkyEditors(QObject):
    """Editors of a sky spec's magnitude limit, zero point and attitude source (with its file);
    `apply` puts their values in a spec, to be checked as a spec file is."""

    changed = Signal()

    def __init__(self, spec: CampaignSpec, bench: Bench | None, parent: QWidget):
        super().__init__(parent)
        self.magnitude_limit = QDoubleSpinBox(minimum=-2.0, maximum=12.0, singleStep=0.5)
        self.magnitude_limit.setDecimals(2)
        self.magnitude_limit.setValue(spec.sky.magnitude_limit)
        self.magnitude_limit.valueChanged.connect(self.changed)
        self.widgets = {
            "magnitude limit": self.magnitude_limit,
            "zero point": self._zero_point_editor(spec, bench),
            "attitudes": self._attitude_editor(spec),
        }

    def _zero_point_editor(self, spec: CampaignSpec, bench: Bench | None) -> QWidget:
        zero_point = spec.sky.zero_point_e_per_s
        self.from_camera = QCheckBox("from the camera's pupil")
        self.from_camera.setChecked(zero_point is None)
        self.from_camera.setToolTip(f"V band, quantum efficiency {spec.sky.qe:g}")
        self.zero_point = QLineEdit()
        width = self.zero_point.fontMetrics().horizontalAdvance("8.888e+88")
        self.zero_point.setMinimumWidth(width + 16)  # the frame and text margins
        if zero_point is None and bench is not None:
            preset = bench.camera.preset
            zero_point = camera_zero_point(preset.focal_length_mm, preset.f_number, spec.sky.qe)
        self.zero_point.setText("" if zero_point is None else f"{zero_point:.4g}")
        self.zero_point.setToolTip("e⁻/s a magnitude-0 star gives at the camera")
        self.zero_point.setEnabled(not self.from_camera.isChecked())
        self.from_camera.toggled.connect(lambda on: self.zero_point.setEnabled(not on))
        self.from_camera.toggled.connect(self.changed)
        self.zero_point.textChanged.connect(self.changed)
        editor = QWidget()
        layout = QVBoxLayout(editor)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.from_camera)
        layout.addWidget(_row(QLabel("or"), self.zero_point, QLabel("e⁻/s at magnitude 0")))
        return editor

    def _attitude_editor(self, spec: CampaignSpec) -> QWidget:
        self.source = QComboBox()
        self.source.addItems(ATTITUDE_SOURCES)
        self.source.setCurrentText(spec.attitudes.source)
        self.file = QLineEdit(spec.attitudes.file)
        self.file.setPlaceholderText("attitude CSV file")
        self.file.textChanged.connect(self.file.setToolTip)
        self.file.setToolTip(self.file.text())
        choose = QPushButton("Choose…")
        choose.clicked.connect(self.choose_file)
        self.file_row = _row(self.file, choose)
        self.slew = QLabel(slew_text(spec))
        self.slew.setWordWrap(True)
        editor = QWidget()
        layout = QVBoxLayout(editor)
        layout.setContentsMargins(0, 0, 0, 0)
        for widget in (self.source, self.file_row, self.slew):
            layout.addWidget(widget)
        self.source.currentTextChanged.connect(self._source_changed)
        self.file.textChanged.connect(self.changed)
        self._source_changed(self.source.currentText())
        return editor

    def _source_changed(self, source: str) -> None:
        self.file_row.setVisible(source == "file")
        self.slew.setVisible(source == "slew")
        self.changed.emit()

    def choose_file(self) -> None:
        start = self.file.text() or str(Path.home())
        path, _ = QFileDialog.getOpenFileName(
            self.parent(), "Attitude file", start, "Attitude CSV (*.csv);;All files (*)"
        )
        if path:
            self.file.setText(path)

    def apply(self, spec: CampaignSpec) -> CampaignSpec:
        """`spec` with the edited values, unchecked (a zero point that is no number stays text,
        for the spec check to name)."""
        text = self.zero_point.text().strip()
        zero_point = None if self.from_camera.isChecked() else _number_or_text(text)
        source = self.source.currentText()
        sky = dataclasses.replace(
            spec.sky, magnitude_limit=self.magnitude_limit.value(), zero_point_e_per_s=zero_point
        )
        file = self.file.text().strip() if source == "file" else ""
        attitudes = dataclasses.replace(spec.attitudes, source=source, file=file)
        return dataclasses.replace(spec, sky=sky, attitudes=attitudes)

    def state(self) -> dict[str, Any]:
        """The edited values, for the session."""
        return {
            "magnitude_limit": self.magnitude_limit.value(),
            "zero_point_from_camera": self.from_camera.isChecked(),
            "zero_point": self.zero_point.text(),
            "attitude_source": self.source.currentText(),
            "attitude_file": self.file.text(),
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Values of `state` (a session's) that have the right type."""
        if isinstance(state.get("magnitude_limit"), (int, float)):
            self.magnitude_limit.setValue(state["magnitude_limit"])
        if isinstance(state.get("zero_point_from_camera"), bool):
            self.from_camera.setChecked(state["zero_point_from_camera"])
        if isinstance(state.get("zero_point"), str):
            self.zero_point.setText(state["zero_point"])
        if state.get("attitude_source") in ATTITUDE_SOURCES:
            self.source.setCurrentText(state["attitude_source"])
        if isinstance(state.get("attitude_file"), str):
            self.file.setText(state["attitude_file"])


def _number_or_text(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def _row(*widgets: QWidget) -> QWidget:
    row = QWidget()
    layout = QHBoxLayout(row)
    layout.setContentsMargins(0, 0, 0, 0)
    for widget in widgets:
        layout.addWidget(widget, 1 if isinstance(widget, QLineEdit) else 0)
    return row


class AttitudePlots(QSplitter):
    """The solved frames' cross- and about-boresight errors: per frame, and their PDF/CDF below."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(Qt.Orientation.Vertical, parent)
        key = "&nbsp;&nbsp; ".join(
            f"<span style='color:rgb{colour}'>{name}</span>"
            for name, colour in ((f"● {CROSS}", CROSS_COLOUR), (f"▼ {ROLL}", ROLL_COLOUR))
        )  # a key under the title, as ErrorDistributionPlot's: no legend over the points
        title = f"attitude error per solved frame<br><small>{key}</small>"
        self.per_frame = pg.PlotWidget(title=title)
        self.per_frame.setLabel("bottom", "frame")
        self.per_frame.setLabel("left", "error (arcsec)")
        self.cross = self.per_frame.plot([], [], pen=pg.mkPen(CROSS_COLOUR), symbol="o")
        self.roll = self.per_frame.plot([], [], pen=pg.mkPen(ROLL_COLOUR), symbol="t")
        for curve, colour in ((self.cross, CROSS_COLOUR), (self.roll, ROLL_COLOUR)):
            curve.setSymbolBrush(colour)
            curve.setSymbolSize(7)
        self.distribution = ErrorDistributionPlot("attitude error")
        self.addWidget(self.per_frame)
        self.addWidget(self.distribution)

    def show_errors(self, solved: Sequence[tuple[int, float, float]]) -> None:
        """(frame, cross-boresight, about-boresight arcsec) of each solved frame."""
        frame, cross, roll = np.array(solved, dtype=float).reshape(-1, 3).T
        self.cross.setData(frame, cross)
        self.roll.setData(frame, roll)
        if len(solved):
            self.distribution.show_errors({CROSS: cross, ROLL: roll})
        else:
            self.distribution.clear_errors()
