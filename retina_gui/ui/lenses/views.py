"""What the lens panel shows of a configuration: the results table and verdict, the to-scale
schematic of screen, lenses and camera pupil with the extremal rays, and the spot diagrams."""

from __future__ import annotations

from typing import Any
from weakref import WeakKeyDictionary

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QPen

from retina_gui.core.design.analysis import SpotDiagram
from retina_gui.core.design.catalog import LensCatalog
from retina_gui.core.design.configuration import DesignReport, FacilityConfig, extremal_rays_mm

WAVELENGTH_COLOURS = ((40, 80, 230), (20, 160, 40), (220, 30, 30))  # F, d, C lines
SPOT_SPACING_UM = 120.0
RAY_PEN = pg.mkPen((255, 140, 0), width=1.5)  # the paper's orange extremal rays


def results_html(design: FacilityConfig, report: DesignReport) -> str:
    """Equivalent lenses, camera, magnification, s_cam, L%max and stage targets, as a table."""

    def eq(name: str, lens) -> str:
        if lens is None:
            return f"<tr><td>{name}</td><td colspan=3>none (collimator-only facility)</td></tr>"
        front, back = report.principal_planes_mm[name]
        return (
            f"<tr><td>{name}</td><td>f = {float(lens.focal_mm):.2f} mm</td>"
            f"<td>H = {front:.2f} mm</td><td>H' = {back:.2f} mm</td></tr>"
        )

    targets = "".join(
        f"<td>{name} <b>{value:.2f}</b> mm</td>" for name, value in report.stage_targets_mm.items()
    )
    return (
        "<table cellspacing=4>"
        + eq("relay", report.relay)
        + eq("collimator", report.collimator)
        + f"<tr><td>camera</td><td>FoV {report.fov_deg:.2f}°</td>"
        f"<td>pupil {design.camera.pupil_mm:.2f} mm</td>"
        f"<td>IFoV {design.camera.ifov_arcsec:.1f}″</td></tr>"
        f"<tr><td>magnification</td><td>M = {report.magnification:.4f}</td>"
        f"<td>s_cam = {report.camera_distance_mm:.1f} mm</td>"
        f"<td>L%max = {report.lens_usage_pct:.1f} %</td>"
        f"<td>screen h_s = {design.screen_height_mm:.2f} mm</td></tr>"
        f"<tr><td>stage targets<br>(first vertex)</td>{targets}</tr>"
        + (
            f"<tr><td colspan=4>camera target moved {report.camera_shift_mm:+.2f} mm from "
            "the least-vignetting s_cam (best focus)</td></tr>"
            if report.camera_shift_mm
            else ""
        )
        + "</table>"
    )


def verdict_html(report: DesignReport) -> str:
    """The constraints a configuration breaks, or its L%max and length when it breaks none;
    then its sensor coverage (red when the tolerance budget leaves part of the sensor dark)."""
    colour = "#080" if report.coverage_under_tolerances >= 1.0 else "#b00"
    coverage = f"<br><span style='color:{colour}'>{report.coverage_text()}</span>"
    if report.violations:
        verdict = "<b style='color:#b00'>not feasible: " + ", ".join(report.violations) + "</b>"
        return verdict + coverage
    usage, length = report.lens_usage_pct, report.total_length_mm
    return (
        f"<b style='color:#080'>feasible, no vignetting (L%max {usage:.1f} %, "
        f"length {length:.0f} mm)</b>"
    ) + coverage


def draw_schematic(
    plot: pg.PlotWidget, design: FacilityConfig, report: DesignReport, catalog: LensCatalog
) -> None:
    """Screen, each lens from its first to its last vertex, the principal planes (dotted),
    the camera pupil and the extremal rays of the equivalent lenses."""
    sketch = _sketches.get(plot)
    if sketch is None:
        sketch = _sketches[plot] = Sketch(plot)
    sketch.begin()
    half_screen = design.screen_height_mm / 2
    screen = report.stage_targets_mm["screen"]
    sketch.lines(
        "screen", [([screen, screen], [-half_screen, half_screen])], pg.mkPen("k", width=4)
    )
    sketch.label("screen", "screen", screen, half_screen)
    systems = [("collimator", design.collimator, (40, 90, 200))]
    if design.has_relay:
        systems.insert(0, ("relay", design.relay, (40, 150, 60)))
    for name, system, colour in systems:
        vertices = system.vertices_mm(report.stage_targets_mm[name], catalog)
        outlines = [
            (
                [first, last, last, first, first],
                [-lens.radius_mm, -lens.radius_mm, lens.radius_mm, lens.radius_mm, -lens.radius_mm],
            )
            for lens, (first, last) in zip(system.lenses, vertices, strict=True)
        ]
        sketch.lines(f"{name} lenses", outlines, pg.mkPen(colour, width=3))
        planes = [
            ([plane, plane], [-system.radius_mm, system.radius_mm])
            for plane in report.principal_planes_mm[name]
        ]
        dotted = pg.mkPen(colour, width=1, style=Qt.PenStyle.DotLine)
        sketch.lines(f"{name} planes", planes, dotted)
        equivalent = report.relay if name == "relay" else report.collimator
        front = report.principal_planes_mm[name][0]
        text = f"{name} f={float(equivalent.focal_mm):.2f}"
        sketch.label(name, text, front, system.radius_mm)
    pupil = report.stage_targets_mm["camera"]
    half_pupil = design.camera.pupil_mm / 2
    stops = [([pupil, pupil], [half_pupil, half_pupil * 2.5])]
    stops.append(([pupil, pupil], [-half_pupil, -half_pupil * 2.5]))
    sketch.lines("pupil", stops, pg.mkPen("k", width=3))
    sketch.label("pupil", "camera pupil", pupil, half_pupil * 2.5)
    rays = [(ray[:, 0], ray[:, 1]) for ray in extremal_rays_mm(design, report)]
    sketch.lines("rays", rays, RAY_PEN)
    sketch.end()
    plot.setXRange(screen - 30, pupil + 60, padding=0)
    top = max(lens.radius_mm for _, system, _ in systems for lens in system.lenses)
    plot.setYRange(-top - 3, top + 8, padding=0)


class Sketch:
    """A plot's named items, made once and then updated in place: a redraw moves their data
    instead of rebuilding the scene (which stalled the event loop for ~50 ms a redraw)."""

    def __init__(self, plot: pg.PlotWidget) -> None:
        self.plot = plot
        self.items: dict[str, pg.GraphicsObject] = {}
        self.drawn: set[str] = set()
        plot.addLine(y=0, pen=pg.mkPen((180, 180, 180), style=Qt.PenStyle.DotLine))

    def begin(self) -> None:
        self.drawn = set()

    def lines(self, key: str, lines: list[tuple], pen: QPen) -> None:
        """Several polylines of one pen as one item (NaN-separated)."""
        xs = np.concatenate([np.append(np.asarray(x, float), np.nan) for x, _ in lines])
        ys = np.concatenate([np.append(np.asarray(y, float), np.nan) for _, y in lines])
        item = self.items.get(f"lines {key}")
        if item is None:
            item = self.items[f"lines {key}"] = self.plot.plot(connect="finite")
        item.setData(xs, ys, pen=pen, connect="finite")
        self.drawn.add(f"lines {key}")

    def label(self, key: str, text: str, z: float, height: float) -> None:
        item = self.items.get(f"label {key}")
        if item is None:
            item = self.items[f"label {key}"] = pg.TextItem(color=(30, 30, 30), anchor=(0.5, 1.0))
            self.plot.addItem(item)
        item.setText(text)
        item.setPos(z, height + 1)
        self.drawn.add(f"label {key}")

    def end(self) -> None:
        """Hide what this drawing did not draw (a relay removed, say)."""
        for key, item in self.items.items():
            item.setVisible(key in self.drawn)


_sketches: WeakKeyDictionary[pg.PlotWidget, Sketch] = WeakKeyDictionary()


def draw_spots(plot: pg.PlotWidget, spots: SpotDiagram, rows: list[dict[str, Any]]) -> None:
    """Each field's spot diagram (three wavelengths, about its centroid), side by side in um,
    labelled with the screen height and the RMS radius of the spot table `rows`."""
    plot.clear()
    if plot.getPlotItem().legend is None:
        plot.addLegend(offset=(5, 5))
    centroids = spots.centroid_mm()
    for index, field in enumerate(spots.fields):
        offset = index * SPOT_SPACING_UM
        for w, colour in enumerate(WAVELENGTH_COLOURS[: len(spots.wavelengths_nm)]):
            valid = spots.valid[index, w]
            xy = 1000 * (spots.xy_mm[index, w][valid] - centroids[index])
            plot.plot(
                xy[:, 0] + offset,
                xy[:, 1],
                pen=None,
                symbol="o",
                symbolSize=2,
                symbolPen=None,
                symbolBrush=colour,
                name=f"{spots.wavelengths_nm[w]:.1f} nm" if index == 0 else None,
            )
        text = f"{field:g} mm\n{rows[index]['rms_um']:.1f} µm"
        label = pg.TextItem(text, color=(30, 30, 30), anchor=(0.5, 0))
        label.setPos(offset, -SPOT_SPACING_UM / 2.5)
        plot.addItem(label)
