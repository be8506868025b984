"""The stability panel's plots: the LoS offset, its spread and the probe temperature against time,
and the offset against temperature with the fitted lines."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QGridLayout, QWidget

from retina_gui.core.compensation.thermal import DriftFit, DriftSample

AXES = (("x", "#1f77b4"), ("y", "#d62728"))
HOUR_S = 3600.0


def _plot(title: str, bottom: str, left: str, legend: bool = True) -> pg.PlotWidget:
    plot = pg.PlotWidget(title=title)
    plot.setLabel("bottom", bottom)
    plot.setLabel("left", left)
    plot.showGrid(x=True, y=True, alpha=0.2)
    plot.getAxis("left").enableAutoSIPrefix(False)  # arcsec, never milli-arcsec
    if legend:
        plot.addLegend(offset=(8, 8))
    return plot


class DriftPlots(QWidget):
    """Four plots of a drift run's samples, redrawn whole as samples arrive (a run has at most
    MAX_SAMPLES of them)."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.offset = _plot("LoS offset (mean error)", "time (h)", "offset (arcsec)")
        self.spread = _plot("spread (standard deviation)", "time (h)", "spread (arcsec)")
        self.temperature = _plot("probe temperature", "time (h)", "temperature (°C)", False)
        self.versus = _plot("offset against temperature", "temperature (°C)", "offset (arcsec)")
        self.offset_curves = [self._curve(self.offset, name, colour) for name, colour in AXES]
        self.spread_curves = [self._curve(self.spread, name, colour) for name, colour in AXES]
        self.temperature_curve = self._curve(self.temperature, None, "#2ca02c")
        self.versus_points = [
            self.versus.plot([], [], pen=None, symbol="o", symbolSize=5, symbolBrush=c, name=n)
            for n, c in AXES
        ]
        self.fit_lines = [
            self.versus.plot([], [], pen=pg.mkPen(c, width=2, style=pg.QtCore.Qt.PenStyle.DashLine))
            for _, c in AXES
        ]
        grid = QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.addWidget(self.offset, 0, 0)
        grid.addWidget(self.spread, 0, 1)
        grid.addWidget(self.temperature, 1, 0)
        grid.addWidget(self.versus, 1, 1)

    @staticmethod
    def _curve(plot: pg.PlotWidget, name: str | None, colour: str) -> pg.PlotDataItem:
        return plot.plot(
            [],
            [],
            pen=pg.mkPen(colour, width=2),
            symbol="o",
            symbolSize=4,
            symbolBrush=colour,
            symbolPen=None,
            name=name,
        )

    def show_samples(self, samples: list[DriftSample]) -> None:
        """The samples so far: time in hours from the first."""
        start = samples[0].time_s if samples else 0.0
        hours = np.array([(s.time_s - start) / HOUR_S for s in samples])
        mean = np.array([s.mean_arcsec for s in samples]).reshape(-1, 2)
        std = np.array([s.std_arcsec for s in samples]).reshape(-1, 2)
        celsius = np.array([s.temperature_c for s in samples])
        for axis in range(2):
            self.offset_curves[axis].setData(hours, mean[:, axis])
            self.spread_curves[axis].setData(hours, std[:, axis])
            self.versus_points[axis].setData(celsius, mean[:, axis])
        self.temperature_curve.setData(hours, celsius)
        if len(samples):  # from zero: a constant spread looks constant
            self.spread.setYRange(0.0, 1.2 * float(std.max()) or 1.0)

    def show_fit(self, fit: DriftFit | None, calibration_temperature_c: float) -> None:
        """The fitted offset lines over the temperatures sampled (none before the fit)."""
        celsius = self.versus_points[0].xData
        for axis, line in enumerate(self.fit_lines):
            if fit is None or celsius is None or len(celsius) == 0:
                line.setData([], [])
                continue
            ends = np.array([celsius.min(), celsius.max()])
            slope = fit.slope_arcsec_per_c[axis]
            offset = fit.offset_at_calibration_arcsec[axis]
            line.setData(ends, slope * (ends - calibration_temperature_c) + offset)
