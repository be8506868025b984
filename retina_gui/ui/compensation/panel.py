"""Compensation preview: a scene, its compensated display frame and the camera's view of it.

Scenes: a star field (point sources, pixelic or sub-pixel compensation), a Moon disc or an image
file (pixelic remap). The frame is shown and grabbed on the bench in a worker; the errors are
measured on the acquired frame (`core.hil.stars`, `core.hil.limb`): centroid errors against each
star's intended LoS, or the Moon's limb offset against its truth ellipse. Needs the current
calibration.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.hil.limb import LimbErrors
from retina_gui.core.hil.preview import (
    SCENES,
    MoonSettings,
    PreviewRequest,
    ScenePreview,
    StarSettings,
    preview_scene,
)
from retina_gui.core.hil.stars import (
    StarErrors,
    error_heat_map,
)
from retina_gui.ui.common.current_calibration import (
    calibrate_then,
    calibration_box,
    calibration_state,
)
from retina_gui.ui.common.plots import FrameView, Thumbnail, make_thumbnail
from retina_gui.ui.common.widgets import restore_widget_values, widget_values
from retina_gui.ui.common.workers import Progress, one_blas_thread
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

MODES = {"sub-pixel (three-pixel split)": "subpixel", "pixelic (nearest pixel)": "pixelic"}
HEAT_CELL_PX = 128
STALE = "STALE:"  # the start of a result's text once what it was measured on changed


@dataclass(frozen=True)
class PreviewResult:
    """A run's scene, compensated, shown and measured, with the three frames' thumbnails."""

    shown: ScenePreview
    thumbnails: tuple[Thumbnail, Thumbnail, Thumbnail]  # intended, display, camera


class CompensationPanel(Panel):
    """Scene -> compensated display frame -> camera frame, with the errors measured."""

    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.result: PreviewResult | None = None
        self.last_statistics: dict[str, Any] = {}
        self._compensator: tuple[int, PixelicCompensator] | None = None

        calibration_group, self.calibration_label = calibration_box(self)

        self.scene = QComboBox()
        self.scene.addItems(SCENES)
        self.n_stars = QSpinBox(minimum=8, maximum=5000, value=300)
        self.bright = QDoubleSpinBox(minimum=-2, maximum=12, value=2.0, singleStep=0.5)
        self.faint = QDoubleSpinBox(minimum=-2, maximum=12, value=6.0, singleStep=0.5)
        self.seed = QSpinBox(minimum=0, maximum=1_000_000, value=0)
        self.separation = QDoubleSpinBox(minimum=2, maximum=200, value=20.0, suffix=" px")
        self.psf_sigma = QDoubleSpinBox(minimum=0, maximum=5, value=0.0, singleStep=0.25)
        self.psf_sigma.setSuffix(" px")
        self.psf_sigma.setSpecialValueText("point sources")
        self.psf_sigma.setToolTip("Gaussian sigma of defocused stars on the screen (0: points)")
        stars = QWidget()
        star_form = QFormLayout(stars)
        star_form.addRow("stars", self.n_stars)
        star_form.addRow("brightest magnitude", self.bright)
        star_form.addRow("faintest magnitude", self.faint)
        star_form.addRow("seed", self.seed)
        star_form.addRow("min separation", self.separation)
        star_form.addRow("defocus (PSF sigma)", self.psf_sigma)
        self.radius = QDoubleSpinBox(minimum=0.05, maximum=5, value=0.8, singleStep=0.1)
        self.radius.setSuffix(" °")
        self.phase = QDoubleSpinBox(minimum=0, maximum=150, value=30.0, suffix=" °")
        self.sun_angle = QDoubleSpinBox(minimum=-180, maximum=180, value=0.0, suffix=" °")
        self.shading = QComboBox()
        self.shading.addItems(["lommel-seeliger", "lambert"])
        moon = QWidget()
        moon_form = QFormLayout(moon)
        moon_form.addRow("angular radius", self.radius)
        moon_form.addRow("phase angle", self.phase)
        moon_form.addRow("Sun direction in image", self.sun_angle)
        moon_form.addRow("shading", self.shading)
        self.image_path = QLineEdit()
        self.image_path.setPlaceholderText("scene.png (display size)")
        browse = QPushButton("Browse…")
        browse.clicked.connect(self.choose_image)
        image = QWidget()
        image_row = QHBoxLayout(image)
        image_row.addWidget(self.image_path, 1)
        image_row.addWidget(browse)
        self.parameters = QStackedWidget()
        for widget in (stars, moon, image):
            self.parameters.addWidget(widget)
        self.scene.currentIndexChanged.connect(self._scene_changed)
        self.mode = QComboBox()
        self.mode.addItems(list(MODES))
        scene_box = QGroupBox("Scene")
        scene_layout = QVBoxLayout(scene_box)
        scene_layout.addWidget(self.scene)
        scene_layout.addWidget(self.parameters)
        mode_row = QHBoxLayout()
        mode_row.addWidget(QLabel("point sources"))
        mode_row.addWidget(self.mode, 1)
        scene_layout.addLayout(mode_row)

        self.run_button = QPushButton("Show on the bench")
        self.run_button.clicked.connect(self.run)
        self.statistics = QLabel("no run yet")
        self.statistics.setWordWrap(True)
        left = QVBoxLayout()
        left.addWidget(calibration_group)
        left.addWidget(scene_box)
        left.addWidget(self.run_button)
        left.addWidget(self.statistics)
        left.addStretch(1)
        left_widget = QWidget()
        left_widget.setLayout(left)
        left_widget.setMaximumWidth(340)

        self.intended_view = FrameView("intended scene (screen)")
        self.display_view = FrameView("compensated display frame")
        self.camera_view = FrameView("camera view on the bench")
        self.heat = pg.PlotWidget(title="error heat map")
        self.heat.invertY(True)
        self.heat_image = pg.ImageItem(axisOrder="row-major")
        self.heat_bar = pg.ColorBarItem(
            values=(0, 1), colorMap=pg.colormap.get("inferno"), interactive=False, rounding=0.01
        )
        self.heat_bar.setImageItem(self.heat_image, insert_in=self.heat.getPlotItem())
        grid = QGridLayout()
        grid.addWidget(self.intended_view, 0, 0)
        grid.addWidget(self.display_view, 0, 1)
        grid.addWidget(self.camera_view, 1, 0)
        grid.addWidget(self.heat, 1, 1)
        row = QHBoxLayout()
        row.addWidget(left_widget)
        row.addLayout(grid, 1)
        self.content.addLayout(row, 1)

        workbench.calibration_changed.connect(lambda *_: self.show_calibration())
        workbench.bench_changed.connect(lambda _bench: self.show_calibration())
        workbench.calibration_changed.connect(lambda *_: self.mark_stale("the calibration"))
        workbench.bench_changed.connect(lambda _bench: self.mark_stale("the bench"))
        for widget in self.session_widgets().values():
            signal = getattr(widget, "valueChanged", None) or getattr(widget, "textChanged", None)
            if isinstance(widget, QComboBox):
                signal = widget.currentTextChanged
            signal.connect(lambda *_: self.mark_stale("the scene settings"))
        self.show_calibration()

    # -- inputs ------------------------------------------------------------------------------------

    def _scene_changed(self, index: int) -> None:
        self.parameters.setCurrentIndex(index)
        self.mode.setEnabled(SCENES[index] == "star field")

    def calibration(self) -> Calibration | None:
        return self.workbench.calibration

    def show_calibration(self) -> None:
        text, ready = calibration_state(self, "Compensation")
        self.calibration_label.setText(text)
        self.run_button.setEnabled(ready)

    def choose_image(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Scene image", "", "Images (*.png *.tif *.tiff *.jpg)"
        )
        if path:
            self.image_path.setText(path)

    # -- the run -----------------------------------------------------------------------------------

    def compensator(self, calibration: Calibration) -> PixelicCompensator:
        """The remap of this calibration, built once (in the worker) and reused."""
        if self._compensator is None or self._compensator[0] != id(calibration):
            self._compensator = (id(calibration), PixelicCompensator(calibration))
        return self._compensator[1]

    def request(self) -> PreviewRequest:
        """The scene the inputs describe."""
        path = self.image_path.text().strip()
        return PreviewRequest(
            scene=self.scene.currentText(),
            mode=MODES[self.mode.currentText()],
            stars=StarSettings(
                n_stars=self.n_stars.value(),
                magnitude_range=(self.bright.value(), self.faint.value()),
                min_separation_px=self.separation.value(),
                seed=self.seed.value(),
                psf_sigma_px=self.psf_sigma.value(),
            ),
            moon=MoonSettings(
                angular_radius_deg=self.radius.value(),
                phase_angle_deg=self.phase.value(),
                sun_position_angle_deg=self.sun_angle.value(),
                shading=self.shading.currentText(),
            ),
            image_path=Path(path) if path else None,
        )

    def run(self) -> None:
        calibration, bench = self.calibration(), self.workbench.bench
        if calibration is None or bench is None:
            self.show_calibration()
            return
        request, lock = self.request(), self.workbench.device_lock

        def work(progress: Progress) -> PreviewResult:
            remap = self.compensator(calibration) if request.scene != "star field" else None
            shown = preview_scene(bench, calibration, request, progress, lock, remap)
            point_like = isinstance(shown.errors, StarErrors)
            stretch = "sqrt" if point_like else "linear"
            thumbnails = tuple(
                make_thumbnail(image, stretch, peak=point_like)
                for image in (shown.intended, shown.display, shown.camera)
            )
            return PreviewResult(shown, thumbnails)

        self.run_button.setEnabled(False)
        self.banner.clear()  # an earlier run's error no longer holds
        self.statistics.setText(f"showing the {request.scene} on the bench…")
        self.tasks.submit(
            f"compensation preview ({request.scene})",
            one_blas_thread(work),
            self.show_result,
            self.failed,
        )

    def failed(self, error: Exception) -> None:
        self.show_calibration()
        self.clear_result("the last run failed (see the message above): nothing to show")
        self.tasks.failed.emit("compensation preview", str(error))

    def clear_result(self, text: str) -> None:
        """No images, markers or statistics of a run that does not describe the bench now."""
        self.result, self.last_statistics = None, {}
        for view in (self.intended_view, self.display_view, self.camera_view):
            view.clear_frame()
        self.heat.getPlotItem().clear()
        self.heat_bar.setVisible(False)
        self.statistics.setText(text)

    def mark_stale(self, what: str) -> None:
        """The shown result was measured before `what` changed: say so, keep it for reference."""
        if self.result is not None and not self.statistics.text().startswith(STALE):
            self.statistics.setText(
                f"{STALE} {what} changed since this run; press Show on the bench again.\n"
                + self.statistics.text()
            )

    def show_result(self, result: PreviewResult) -> None:
        self.result = result
        self.show_calibration()
        views = (self.intended_view, self.display_view, self.camera_view)
        for view, thumb in zip(views, result.thumbnails, strict=True):
            view.show_thumbnail(thumb)
            view.clear_overlays()  # markers of an earlier scene
        errors = result.shown.errors
        self.heat.getPlotItem().clear()
        self.heat.setLabel("bottom", "")
        self.heat_bar.setVisible(False)
        if isinstance(errors, StarErrors):
            self.show_star_errors(result, errors)
        elif isinstance(errors, LimbErrors):
            self.show_limb_errors(errors)
        else:
            self.last_statistics = {}
            self.statistics.setText(
                f"image shown with pixelic compensation at {result.shown.exposure_us:.0f} µs (no "
                "truth to measure against)"
            )

    def show_star_errors(self, result: PreviewResult, errors: StarErrors) -> None:
        stats = errors.statistics
        self.last_statistics = stats
        arcsec, px = stats["error_arcsec"], stats["error_px"]
        self.statistics.setText(
            f"{result.shown.mode}: {stats['matched']} of the {stats['stars']} stars in view "
            "matched "
            f"({stats['unmatched_stars']} unmatched, {stats['saturated_stars']} saturated). "
            "Centroid error vs intended LoS: p50 "
            f"{arcsec['p50']:.2f}″, p95 {arcsec['p95']:.2f}″, p99 {arcsec['p99']:.2f}″, max "
            f"{arcsec['max']:.2f}″; p99 {px['p99']:.3f} px"
        )
        self.camera_view.overlay("matched stars", errors.spots_px, (44, 160, 44), "o", 24.0)
        camera = self.calibration().camera
        heat = error_heat_map(
            errors.spots_px, errors.error_arcsec, camera.width, camera.height, HEAT_CELL_PX
        )
        top = float(np.nanmax(heat)) if np.isfinite(heat).any() else 1.0
        self.heat.setTitle("mean centroid error per cell (arcsec)")
        self.heat.getPlotItem().invertY(True)  # camera pixels, y down (a limb plot turned it)
        self.heat.addItem(self.heat_image)
        self.heat_image.setImage(np.nan_to_num(heat, nan=0.0))
        self.heat_image.setRect(0, 0, heat.shape[1] * HEAT_CELL_PX, heat.shape[0] * HEAT_CELL_PX)
        self.heat_bar.setLevels(low=0.0, high=top)
        self.heat_bar.setVisible(True)

    def show_limb_errors(self, errors: LimbErrors) -> None:
        stats = errors.statistics
        self.last_statistics = stats
        absolute = stats["abs_offset_arcsec"]
        self.statistics.setText(
            f"Moon limb, {stats['limb_points']} lit-limb edge points ({stats['rejected_points']} "
            f"rejected): offset from the intended limb mean {stats['mean_offset_px']:+.3f} px "
            f"({stats['mean_offset_arcsec']:+.2f}″), median {stats['median_offset_px']:+.3f} px; "
            f"|offset| p50 {absolute['p50']:.2f}″, p95 {absolute['p95']:.2f}″, max "
            f"{absolute['max']:.2f}″. Limb centre shifted by "
            f"{np.hypot(*stats['centre_shift_px']):.2f} px, radius by "
            f"{stats['radius_change_px']:+.2f} px"
        )
        self.camera_view.overlay("intended limb", errors.truth.points(360), (214, 39, 40), "+", 6.0)
        self.camera_view.overlay("limb edge points", errors.limb_px, (44, 160, 44), "o", 8.0)
        rel = errors.limb_px - errors.truth.centre_px
        rel /= np.linalg.norm(rel, axis=1, keepdims=True)
        towards = rel.sum(axis=0)  # the middle of the lit limb: towards the Sun
        angle = np.degrees(np.arctan2(rel @ [-towards[1], towards[0]], rel @ towards))
        order = np.argsort(angle)
        self.heat.setTitle("limb offset along the lit limb (camera px, + outwards)")
        self.heat_bar.setVisible(False)
        self.heat.getPlotItem().invertY(False)
        self.heat.plot(angle[order], errors.offset_px[order], pen=None, symbol="o", symbolSize=4)
        self.heat.setLabel("bottom", "position angle from the Sun direction, camera (deg)")

    def session_widgets(self) -> dict[str, QWidget]:
        return {
            "scene": self.scene,
            "n_stars": self.n_stars,
            "bright_magnitude": self.bright,
            "faint_magnitude": self.faint,
            "seed": self.seed,
            "min_separation_px": self.separation,
            "star_psf_sigma_px": self.psf_sigma,
            "angular_radius_deg": self.radius,
            "phase_angle_deg": self.phase,
            "sun_position_angle_deg": self.sun_angle,
            "shading": self.shading,
            "mode": self.mode,
            "image_path": self.image_path,
        }

    def session_state(self) -> dict[str, Any]:
        return widget_values(self.session_widgets())

    def restore_session(self, state: dict[str, Any]) -> None:
        restore_widget_values(self.session_widgets(), state)

    def populate(self) -> None:
        """For a screenshot: calibrate if needed, then a 60-degree Moon on the bench."""
        if self.workbench.bench is None:
            return
        self.scene.setCurrentText("Moon")
        self.phase.setValue(60.0)
        if self.calibration() is not None:
            self.run()
            return
        calibrate_then(self, "fitted for the preview", self.run)


register_panel("compensation", "Compensation preview", CompensationPanel)
