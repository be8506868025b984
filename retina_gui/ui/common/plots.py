"""Error plots of the calibration wizard and the compensation panel (paper section 5.2 figures).

An angular-error PDF/CDF with the camera and screen IFoV lines, a 2-D pixel-error scatter with the
camera pixel and the screen pixel (as the camera sees it) drawn as boxes, and a frame view with
point overlays. Images are shown decimated: a panel never pushes a full frame per update.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pyqtgraph as pg
from numpy.typing import NDArray
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QWidget

from retina_gui.core.calibration.statistics import distribution

CAMERA_PEN = pg.mkPen((214, 39, 40), width=2, style=Qt.PenStyle.DashLine)
SCREEN_PEN = pg.mkPen((148, 103, 189), width=2, style=Qt.PenStyle.DashLine)
THUMBNAIL_WIDTH = 640


def thumbnail(
    frame: NDArray, width: int = THUMBNAIL_WIDTH, peak: bool = False
) -> tuple[NDArray, float]:
    """A copy of `frame` at most `width` px wide, and its scale (thumbnail px / frame px).

    Area-averaged, or with `peak` the maximum of each block so point sources stay visible.
    """
    frame = np.asarray(frame, dtype=np.float32)
    factor = int(np.ceil(frame.shape[1] / width))
    if factor <= 1:
        return frame, 1.0
    size = (frame.shape[1] // factor, frame.shape[0] // factor)
    if peak:  # OpenCV throughout: it releases the GIL, numpy's strided reductions do not
        frame = cv2.dilate(frame, np.ones((factor, factor), np.uint8))
        return cv2.resize(frame, size, interpolation=cv2.INTER_NEAREST), size[0] / frame.shape[1]
    return cv2.resize(frame, size, interpolation=cv2.INTER_AREA), size[0] / frame.shape[1]


@dataclass(frozen=True)
class Thumbnail:
    """A decimated, stretched frame ready to show: made in a worker, shown on the GUI thread."""

    image: NDArray[np.float32]
    scale: float  # thumbnail px per frame px
    levels: tuple[float, float]


def make_thumbnail(frame: NDArray, stretch: str = "linear", peak: bool = False) -> Thumbnail:
    """Decimate (`thumbnail`) and stretch a frame; 'sqrt' lifts faint point sources."""
    small, scale = thumbnail(frame, peak=peak)
    if stretch == "sqrt":
        small = np.sqrt(np.clip(small - np.percentile(small, 5), 0, None))
    high = float(np.percentile(small, 99.95)) or 1.0
    return Thumbnail(small, scale, (float(small.min()), high))


class FrameView(pg.PlotWidget):
    """A frame (decimated) in image coordinates (y down) with scatter overlays in frame px."""

    def __init__(self, title: str = "", parent: QWidget | None = None):
        super().__init__(parent=parent, title=title)
        self.image = pg.ImageItem(axisOrder="row-major")
        self.addItem(self.image)
        self.invertY(True)
        self.setAspectLocked(True)
        self.overlays: dict[str, pg.PlotCurveItem] = {}
        self.marker_counts: dict[str, int] = {}
        self.legend = self.addLegend(offset=(5, 5))

    def show_frame(self, frame: NDArray, stretch: str = "linear", peak: bool = False) -> None:
        """Show `frame` decimated here (small frames; workers pass `Thumbnail`s instead)."""
        self.show_thumbnail(make_thumbnail(frame, stretch, peak))

    def show_thumbnail(self, thumb: Thumbnail) -> None:
        """Show a decimated frame in the full frame's pixel coordinates."""
        self.image.setImage(thumb.image, levels=thumb.levels)
        height, width = thumb.image.shape[:2]
        self.image.setRect(0, 0, width / thumb.scale, height / thumb.scale)

    def clear_overlays(self) -> None:
        """Remove every overlay with its legend entry (markers of an earlier result)."""
        for item in self.overlays.values():
            self.removeItem(item)  # the plot item takes it out of the legend too
        self.overlays.clear()
        self.marker_counts.clear()

    def clear_frame(self) -> None:
        """No frame and no overlay: nothing to show for the current state (PlotWidget's own
        `clear` empties the plot item, the image item with it)."""
        self.image.clear()
        self.clear_overlays()

    def overlay(self, name: str, xy_px: NDArray, colour, symbol: str = "o", size: float = 9.0):
        """Markers at frame pixels `xy_px` under legend `name` (replaces the previous ones).

        Markers are line segments of one curve (`marker_segments`), so thousands of them cost
        one path, not one graphics item each.
        """
        if name not in self.overlays:
            item = pg.PlotCurveItem(pen=pg.mkPen(colour, width=1.5), name=name)
            self.addItem(item)  # a named item joins the legend
            self.overlays[name] = item
        xy = np.asarray(xy_px, dtype=float).reshape(-1, 2)
        self.marker_counts[name] = len(xy)
        x, y = marker_segments(xy, size, symbol)
        self.overlays[name].setData(x, y, connect="pairs")


def marker_segments(xy: NDArray, size: float, symbol: str) -> tuple[NDArray, NDArray]:
    """Segment end points (x, y, paired) drawing a box ('o'), a cross ('x') or a plus ('+')."""
    h = size / 2
    shapes = {
        "o": [(-h, -h, h, -h), (h, -h, h, h), (h, h, -h, h), (-h, h, -h, -h)],
        "x": [(-h, -h, h, h), (-h, h, h, -h)],
        "+": [(-h, 0, h, 0), (0, -h, 0, h)],
    }
    segments = np.asarray(shapes[symbol], dtype=float)  # (k, 4): x0, y0, x1, y1
    ends = segments.reshape(-1, 2, 2)  # (k, 2 ends, xy)
    points = xy[:, None, None, :] + ends[None]  # (n, k, 2, 2)
    return points[..., 0].ravel(), points[..., 1].ravel()


class ArcsecLogAxis(pg.AxisItem):
    """A log axis labelled in plain numbers (0.1, 1, 10, 100), not 10 to a power."""

    def logTickStrings(self, values, scale, spacing):  # noqa: N802 - pyqtgraph's name
        return [f"{value:g}" for value in 10 ** np.asarray(values, dtype=float) * scale]


class ErrorDistributionPlot(pg.PlotWidget):
    """PDF (bars) and CDF (line, right scale 0-1) of angular errors, with the IFoV lines; a
    colour key under the title names each error set and IFoV, so no legend covers a curve.

    The error axis is logarithmic so sub-arcsec residuals and the ~30 arcsec IFoVs share one
    readable plot; the PDF is per decade of error.
    """

    BINS = 50

    def __init__(self, title: str = "angular error", parent: QWidget | None = None):
        super().__init__(parent=parent, title=title, axisItems={"bottom": ArcsecLogAxis("bottom")})
        self.title = title
        self.setLabel("bottom", "error (arcsec, log scale)")
        self.getAxis("bottom").setLogMode(True)
        self.setLabel("left", "PDF (bars, per decade)")
        self.cdf_box = pg.ViewBox()
        self.showAxis("right")
        self.scene().addItem(self.cdf_box)
        self.getAxis("right").linkToView(self.cdf_box)
        self.getAxis("right").setLabel("CDF")
        self.cdf_box.setXLink(self.getPlotItem())
        self.cdf_box.setYRange(0, 1.02)
        self.getPlotItem().vb.sigResized.connect(self._sync_views)
        self.curves: list = []

    def _sync_views(self) -> None:
        self.cdf_box.setGeometry(self.getPlotItem().vb.sceneBoundingRect())

    def clear_errors(self) -> None:
        """No error set: an empty plot under its bare title."""
        self.clear()
        for item in self.curves:
            self.cdf_box.removeItem(item)
        self.curves = []
        self.setTitle(self.title)

    def show_errors(
        self,
        series: dict[str, NDArray],
        camera_ifov_arcsec: float | None = None,
        screen_ifov_arcsec: float | None = None,
    ) -> None:
        """One PDF/CDF per named error set, on shared log-spaced bins."""
        self.clear_errors()
        colours = [(31, 119, 180), (44, 160, 44), (255, 127, 14)]
        keys: list[tuple[str, tuple[int, ...]]] = []  # (text, colour) of the title's key
        pooled = np.concatenate([np.ravel(v) for v in series.values()])
        ifovs = [v for v in (camera_ifov_arcsec, screen_ifov_arcsec) if v is not None]
        low = max(float(np.percentile(pooled, 0.5)) / 2, 1e-3)
        high = max([float(pooled.max()), *ifovs]) * 1.3
        edges = np.logspace(np.log10(low), np.log10(high), self.BINS + 1)
        for (name, values), colour in zip(series.items(), colours, strict=False):
            log_values = np.log10(np.clip(values, low, high))
            dist = distribution(log_values, bins=np.log10(edges))
            self.addItem(
                pg.PlotDataItem(
                    dist.edges,
                    dist.pdf,
                    stepMode="center",
                    fillLevel=0,
                    brush=(*colour, 70),
                    pen=pg.mkPen(colour),
                )
            )
            cdf = pg.PlotDataItem(dist.edges[1:], dist.cdf, pen=pg.mkPen(colour, width=2))
            self.cdf_box.addItem(cdf)
            self.curves.append(cdf)
            keys.append((name, colour))
        for ifov, pen, label in (
            (camera_ifov_arcsec, CAMERA_PEN, "camera IFoV"),
            (screen_ifov_arcsec, SCREEN_PEN, "screen IFoV"),
        ):
            if ifov is not None:  # named in the title's key, never written over the curves
                self.addItem(pg.InfiniteLine(np.log10(ifov), angle=90, pen=pen))
                keys.append((f"┆ {label} {ifov:.1f}″", pen.color().getRgb()[:3]))
        self.key = "&nbsp;&nbsp; ".join(
            f"<span style='color:rgb{c}'>{text}</span>" for text, c in keys
        )
        self.setTitle(f"{self.title}<br><small>{self.key}</small>")
        self.setXRange(np.log10(low), np.log10(high), padding=0.02)
        self._sync_views()


class PixelErrorPlot(pg.PlotWidget):
    """2-D PDF of pixel errors (camera px) with the camera pixel and the screen pixel as boxes."""

    BINS = 41

    def __init__(self, title: str = "2-D pixel error PDF", parent: QWidget | None = None):
        super().__init__(parent=parent, title=title)
        self.setLabel("bottom", "x error (camera px)")
        self.setLabel("left", "y error (camera px)")
        for axis in ("bottom", "left"):
            self.getAxis(axis).enableAutoSIPrefix(False)
        self.setAspectLocked(True)
        self.legend = self.addLegend(offset=(5, 5))
        self.image = pg.ImageItem(axisOrder="row-major")
        self.image.setColorMap(pg.colormap.get("viridis"))

    def show_errors(self, error_px: NDArray, screen_pixel_px: float | None = None) -> None:
        """Histogram of (dx, dy); boxes of one camera pixel and of one screen pixel (camera px)."""
        self.clear()
        self.legend.clear()
        error = np.asarray(error_px, dtype=float).reshape(-1, 2)
        # zoom on the errors; the pixel boxes show when the errors reach them
        reach = max(float(np.percentile(np.abs(error), 99.5)) if len(error) else 0.0, 0.05)
        reach *= 1.3
        edges = np.linspace(-reach, reach, self.BINS + 1)
        density, _, _ = np.histogram2d(error[:, 1], error[:, 0], bins=(edges, edges), density=True)
        self.image.setImage(density, levels=(0, float(density.max()) or 1.0))
        self.image.setRect(-reach, -reach, 2 * reach, 2 * reach)
        self.addItem(self.image)
        for side, pen, label in (
            (1.0, CAMERA_PEN, "camera pixel"),
            (screen_pixel_px, SCREEN_PEN, "screen pixel"),
        ):
            if side is not None:
                h = side / 2
                name = f"{label} ±{h:.2f} px" + (" (off scale)" if h > reach else "")
                box = pg.PlotDataItem([-h, h, h, -h, -h], [-h, -h, h, h, -h], pen=pen, name=name)
                self.addItem(box)
        self.setRange(xRange=(-reach, reach), yRange=(-reach, reach))
