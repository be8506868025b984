"""HIL campaign: run a campaign spec on the bench, frame after frame, and watch its errors.

The spec (a bundled one of resources/campaigns or any TOML file), the number of frames and the
output directory are chosen here; `run_campaign` does the work in the panel's worker under the
device lock. After each frame the worker reads the frame's log line (`frames.jsonl`) and its
camera TIFF, so the table, the latest frame and the p99 plot follow the run. Cancel stops between
frames; Start on the same directory resumes.

The table's columns follow the campaign kind. A sky campaign's magnitude limit, zero point and
attitude source can be changed here (checked as a spec file is); its table says per frame whether
the reference tracker solved it, the cross- and about-boresight (roll) errors and the stars shown,
with the stars not shown of the selected (or latest) frame under it, and its plots the attitude
errors per frame and their PDF/CDF.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyqtgraph as pg
from numpy.typing import NDArray
from PySide6.QtCore import QStandardPaths, Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QPushButton,
    QScrollArea,
    QSpinBox,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from retina_gui.core.design.glass import RESOURCES
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import (
    CampaignSpec,
    CampaignSummary,
    campaign_spec_from_dict,
    load_campaign_spec,
    run_campaign,
)
from retina_gui.core.hil.campaign.directory import parse_log, read_manifest, spec_refusal
from retina_gui.ui.campaign.sky import (
    EDITED,
    AttitudePlots,
    SkyEditors,
    sky_details,
    stars_not_shown,
)
from retina_gui.ui.common.current_calibration import (
    calibrate_then,
    calibration_box,
    calibration_state,
)
from retina_gui.ui.common.error_reporting import user_message
from retina_gui.ui.common.plots import thumbnail
from retina_gui.ui.common.workers import Progress, one_blas_thread
from retina_gui.ui.panels import Panel, register_panel
from retina_gui.ui.workbench import Workbench

CAMPAIGN_DIR = RESOURCES / "campaigns"
OPEN_ITEM = "Open…"
TASK = "HIL campaign"
COLUMNS = {
    "stars": ("frame", "matched / visible", "p50 ″", "p99 ″", "measurement error"),
    "moon": ("frame", "limb points", "p50 ″", "p99 ″", "measurement error"),
    "sky": (
        "frame",
        "solved",
        "cross ″",
        "roll ″",
        "shown / in field",
        "centroid p99 ″",
        "measurement error",
    ),
}
SCREENSHOT_FRAMES = 3


@dataclass(frozen=True)
class FrameRow:
    """One frame as the table shows it: from its `frames.jsonl` entry."""

    frame: int
    cells: tuple[str, ...]  # under the kind's COLUMNS after "frame"
    p99_arcsec: float | None
    attitude_arcsec: tuple[float, float] | None = None  # sky, solved: cross, about boresight
    stars: str = ""  # sky: the stars not shown, in words


def frame_row(entry: dict) -> FrameRow:
    """The table row of a log entry (star, Moon or sky frame)."""
    if "attitude_icrs_to_camera_quat" in entry:
        return sky_row(entry)
    stats = entry.get("statistics") or {}
    if "matched" in stats:
        count, arcsec = f"{stats['matched']} / {stats['stars']}", stats["error_arcsec"]
        if stats.get("stars_off_screen"):  # in the camera's field, but off the display
            count += f" ({stats['stars_off_screen']} off screen)"
    elif "limb_points" in stats:
        count = f"{stats['limb_points']} limb pts ({stats['rejected_points']} rejected)"
        arcsec = stats["abs_offset_arcsec"]
    else:
        count, arcsec = "—", {}
    cells = (count, _arcsec(arcsec.get("p50")), _arcsec(arcsec.get("p99")))
    return FrameRow(
        int(entry["frame"]), (*cells, entry.get("measurement_error", "")), arcsec.get("p99")
    )


def sky_row(entry: dict) -> FrameRow:
    """The table row of a sky frame: its attitude solution and its stars."""
    stats, solution = entry.get("statistics") or {}, entry.get("solution") or {}
    solved = bool(solution.get("solved"))
    attitude = (
        (solution["cross_boresight_arcsec"], solution["about_boresight_arcsec"]) if solved else None
    )
    shown = f"{stats['stars_shown']} / {stats['stars_in_field']}" if "stars_shown" in stats else "—"
    p99 = (stats.get("error_arcsec") or {}).get("p99")
    cross, about = attitude or (None, None)
    cells = ("yes" if solved else "no", _arcsec(cross), _arcsec(about), shown, _arcsec(p99))
    return FrameRow(
        int(entry["frame"]),
        (*cells, entry.get("measurement_error", "")),
        p99,
        attitude,
        stars_not_shown(entry.get("stars", [])),
    )


def resume_state(out: Path, spec: CampaignSpec) -> tuple[str, bool]:
    """What Start will do with `out` (a new campaign, a resume, an extension, or a refusal, in
    plain words) and whether it will start at all."""
    try:
        manifest = read_manifest(out)
    except RetinaError as error:
        return f"Start will refuse it: {error}", False
    except OSError as error:
        return f"Start will refuse it: {out} cannot be read ({error.strerror})", False
    if manifest is None:
        return f"new campaign of {spec.frames} frames", True
    refusal = spec_refusal(manifest.spec, spec, out)
    if refusal is not None:
        return f"Start will refuse it: {refusal}", False
    done = sum(1 for index in parse_log(out)[0] if index < spec.frames)
    if done == spec.frames:
        return f"complete: all {done} frames are logged (Start only sums them up again)", True
    if manifest.spec["frames"] < spec.frames:
        return (
            f"extends the campaign of {manifest.spec['frames']} frames: {done} of {spec.frames} "
            "done",
            True,
        )
    return f"resumes {done} of {spec.frames} frames", True


def spec_details(spec: CampaignSpec) -> list[tuple[str, str]]:
    """The spec's settings as (label, value) rows."""
    exposure = "auto (first frame)" if spec.exposure_us is None else f"{spec.exposure_us:g} µs"
    rows = [
        ("kind", spec.kind),
        ("frames", str(spec.frames)),
        ("seed", str(spec.seed)),
        ("compensation", spec.compensation),
        ("exposure", exposure),
    ]
    if spec.kind == "sky":
        return [*rows, *sky_details(spec)]
    if spec.kind == "stars":
        s = spec.stars
        scene = (
            f"{s.n_stars} stars, magnitudes {s.magnitudes[0]:g}–{s.magnitudes[1]:g}, slope "
            f"{s.count_slope:g}, separation ≥ {s.min_separation_px:g} px, PSF σ "
            f"{s.psf_sigma_px:g} px"
        )
    else:
        m = spec.moon
        scene = (
            f"radius {m.angular_radius_deg[0]:g}–{m.angular_radius_deg[1]:g}°, phase "
            f"{m.phase_deg[0]:g}–{m.phase_deg[1]:g}°, Sun angle {m.sun_angle_deg[0]:g}–"
            f"{m.sun_angle_deg[1]:g}°, centre offset {m.centre_offset_px[0]:g}–"
            f"{m.centre_offset_px[1]:g} px, {m.shading}"
        )
    return [*rows, ("scene", scene)]


def default_out_dir(spec_path: Path) -> Path:
    """`<AppDataLocation>/campaigns/<spec stem>`."""
    base = Path(QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation))
    return base / "campaigns" / spec_path.stem


def format_summary(summary: CampaignSummary) -> str:
    """The campaign-wide line shown when a run ends."""
    what = "limb |offset|" if summary.kind == "moon" else "star centroid errors"
    text = f"{summary.frames} frames at {summary.exposure_us:.0f} µs"
    if summary.errors_arcsec is not None:
        e = summary.errors_arcsec
        text += (
            f"; {what}: p50 {e['p50']:.2f}″, p95 {e['p95']:.2f}″, p99 {e['p99']:.2f}″, max "
            f"{e['max']:.2f}″"
        )
    if summary.kind == "stars":
        text += f"; {summary.frames_with_unmatched_stars} frames with unmatched stars"
    if summary.stars_off_screen:
        text += f"; {summary.stars_off_screen} stars off screen (sensor coverage)"
    if summary.attitude is not None:
        text += f"; {attitude_summary_text(summary.attitude)}"
    if summary.failed_frames:
        text += f"; measurement failed on frames {', '.join(map(str, summary.failed_frames))}"
    if summary.health is not None:
        text += f"; {summary.health['message']}"
    return "; ".join([text, *(f"warning: {w}" for w in summary.warnings)])


def attitude_summary_text(attitude: dict) -> str:
    """The sky campaign's attitude score in words: solved %, APE > 300″ %, cross and roll p99."""
    text = f"attitude solved on {attitude['solved_pct']:.0f}% of {attitude['frames']} frames"
    if attitude["ape_over_300_pct"] is not None:
        text += f", APE > 300″ on {attitude['ape_over_300_pct']:.1f}% of them"
    for key, name in (("cross_boresight_arcsec", "cross"), ("about_boresight_arcsec", "roll")):
        if attitude[key] is not None:
            text += f", {name} p99 {attitude[key]['p99']:.2f}″"
    return text


class CampaignPanel(Panel):
    """Spec, frames and output directory -> a campaign on the bench, followed frame by frame."""

    frame_done = Signal(object, object)  # (log entry, (decimated camera frame, scale) or None)

    def __init__(self, workbench: Workbench, parent: QWidget | None = None):
        super().__init__(workbench, parent)
        self.directory_ok = False  # Start will accept the output directory with the spec
        self.spec: CampaignSpec | None = None
        self.spec_path: Path | None = None
        self.summary: CampaignSummary | None = None
        self.rows: dict[int, FrameRow] = {}
        self.table_kind = ""  # the campaign kind the table's columns and plots are for
        self.sky_editors: SkyEditors | None = None
        self._done = (0, 0)
        self._scratch: tempfile.TemporaryDirectory | None = None

        calibration_group, self.calibration_label = calibration_box(self)
        left = QVBoxLayout()
        left.addWidget(calibration_group)
        left.addWidget(self._spec_box())
        left.addWidget(self._run_box())
        left.addStretch(1)
        left_widget = QWidget()
        left_widget.setLayout(left)
        left_scroll = QScrollArea()  # scrolls, not squeezes, when the settings outgrow the height
        left_scroll.setWidget(left_widget)
        left_scroll.setWidgetResizable(True)
        left_scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        left_scroll.setFrameShape(QFrame.Shape.NoFrame)
        left_scroll.viewport().setAutoFillBackground(False)  # the panel's background, not the
        left_widget.setAutoFillBackground(False)  # window's that setWidget gives it
        left_scroll.setFixedWidth(380)

        self.table = QTableWidget(0, 0)
        self.table.verticalHeader().setVisible(False)
        self.table.verticalHeader().setDefaultSectionSize(self.table.fontMetrics().height() + 8)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.itemSelectionChanged.connect(self.show_stars)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self.frame_view = pg.PlotWidget(title="latest camera frame")
        self.frame_view.invertY(True)
        self.frame_view.setAspectLocked(True)
        self.frame_image = pg.ImageItem(axisOrder="row-major")
        self.frame_view.addItem(self.frame_image)
        self.p99_plot = pg.PlotWidget(title="per-frame p99 error")
        self.p99_plot.setLabel("bottom", "frame")
        self.p99_plot.setLabel("left", "p99 error (arcsec)")
        self.p99_curve = self.p99_plot.plot([], [], symbol="o", symbolSize=6)
        self.attitude_plots = AttitudePlots()
        self.plots = QSplitter()
        for widget in (self.frame_view, self.p99_plot, self.attitude_plots):
            self.plots.addWidget(widget)
        self.stars_label = QLabel()
        self.stars_label.setWordWrap(True)
        table_box = QWidget()
        table_layout = QVBoxLayout(table_box)
        table_layout.setContentsMargins(0, 0, 0, 0)
        table_layout.addWidget(self.table, 1)
        table_layout.addWidget(self.stars_label)
        right = QSplitter(Qt.Orientation.Vertical)
        right.addWidget(table_box)
        right.addWidget(self.plots)
        row = QHBoxLayout()
        row.addWidget(left_scroll)
        row.addWidget(right, 1)
        self.content.addLayout(row, 1)

        self.frame_done.connect(self.show_frame)
        self.tasks.finished.connect(self._finished)
        workbench.calibration_changed.connect(lambda *_: self.show_calibration())
        workbench.bench_changed.connect(lambda _bench: self.show_calibration())
        self._fill_specs()
        self.show_calibration()

    # -- layout ------------------------------------------------------------------------------------

    def _spec_box(self) -> QGroupBox:
        self.spec_combo = QComboBox()
        self.spec_combo.activated.connect(self._spec_activated)
        self.details = QFormLayout()
        box = QGroupBox("Campaign spec")
        layout = QVBoxLayout(box)
        layout.addWidget(self.spec_combo)
        layout.addLayout(self.details)
        return box

    def _run_box(self) -> QGroupBox:
        self.frames = QSpinBox(minimum=1, maximum=1_000_000)
        self.frames.valueChanged.connect(lambda _n: self.show_resume_state())
        self.out_dir = QLineEdit()
        self.out_dir.textChanged.connect(lambda _text: self.show_resume_state())
        self.out_dir.textChanged.connect(self.out_dir.setToolTip)  # the whole path, when cut
        choose = QPushButton("Choose…")
        choose.clicked.connect(self.choose_out_dir)
        out_row = QHBoxLayout()
        out_row.addWidget(self.out_dir, 1)
        out_row.addWidget(choose)
        self.resume_label = QLabel()
        self.resume_label.setWordWrap(True)
        self.start_button = QPushButton("Start")
        self.start_button.clicked.connect(self.start)
        self.status = QLabel("no run yet")
        self.status.setWordWrap(True)
        box = QGroupBox("Run")
        form = QFormLayout(box)
        form.addRow("frames to run", self.frames)
        form.addRow("output directory", out_row)
        form.addRow(self.resume_label)
        form.addRow(self.start_button)
        form.addRow(self.status)
        return box

    # -- inputs ------------------------------------------------------------------------------------

    def _fill_specs(self) -> None:
        for path in sorted(CAMPAIGN_DIR.glob("*.toml")):
            self.spec_combo.addItem(path.stem, str(path))
        self.spec_combo.addItem(OPEN_ITEM)
        index = self.spec_combo.findText("stars-subpixel")
        self.spec_combo.setCurrentIndex(max(index, 0))
        self._spec_activated(self.spec_combo.currentIndex())

    def _spec_activated(self, index: int) -> None:
        path = self.spec_combo.itemData(index)
        if path is None:  # "Open…"
            chosen, _ = QFileDialog.getOpenFileName(
                self, "Campaign spec", str(CAMPAIGN_DIR), "Campaign specs (*.toml)"
            )
            if not chosen:
                self._select_current_spec()
                return
            path = Path(chosen)
        self.select_spec(Path(path))

    def _select_current_spec(self) -> None:
        if self.spec_path is not None:
            self.spec_combo.setCurrentIndex(self.spec_combo.findData(str(self.spec_path)))

    def select_spec(self, path: Path) -> None:
        """Load and show the spec at `path`; a spec that fails to load is reported, not kept."""
        try:
            spec = load_campaign_spec(path)
        except RetinaError as error:
            self.banner.show_error(error)
            self._select_current_spec()
            return
        if self.spec_combo.findData(str(path)) < 0:
            self.spec_combo.insertItem(self.spec_combo.count() - 1, path.name, str(path))
        self.spec, self.spec_path = spec, path
        self.spec_combo.setCurrentIndex(self.spec_combo.findData(str(path)))
        self._show_details(spec)
        if not self.tasks.is_busy():  # a running campaign keeps its table
            self.show_kind(spec.kind)
        self.frames.setValue(spec.frames)
        self.out_dir.setText(str(default_out_dir(path)))
        self.show_resume_state()

    def _show_details(self, spec: CampaignSpec) -> None:
        """The spec's settings; a sky spec's most changed ones as editors."""
        while self.details.rowCount():
            self.details.removeRow(0)  # deletes the previous editors too
        self.sky_editors = None
        if spec.kind == "sky":
            self.sky_editors = SkyEditors(spec, self.workbench.bench, self)
            self.sky_editors.changed.connect(self.show_resume_state)
        for label, value in spec_details(spec):
            if self.sky_editors is not None and label in EDITED:
                self.details.addRow(label, self.sky_editors.widgets[label])
                continue
            text = QLabel(value)
            text.setWordWrap(True)
            self.details.addRow(label, text)

    def show_kind(self, kind: str) -> None:
        """Columns and plots for campaigns of `kind`; rows of another kind are cleared."""
        if kind == self.table_kind:
            return
        self.table_kind = kind
        self.rows.clear()
        self.table.setRowCount(0)
        self.table.setColumnCount(len(COLUMNS[kind]))
        self.table.setHorizontalHeaderLabels(COLUMNS[kind])
        sky = kind == "sky"
        self.p99_plot.setVisible(not sky)
        self.attitude_plots.setVisible(sky)
        self.plots.setSizes([1000, 0 if sky else 1000, 1200 if sky else 0])  # proportions
        self.stars_label.setVisible(kind == "sky")
        self._fill_table()

    def choose_out_dir(self) -> None:
        path = QFileDialog.getExistingDirectory(
            self, "Campaign output directory", self.out_dir.text()
        )
        if path:
            self.out_dir.setText(path)

    def run_spec(self) -> CampaignSpec | None:
        """The spec with the chosen number of frames (and sky settings), checked as a spec file
        is; None without a spec. RetinaError names a value the check refuses."""
        if self.spec is None or self.spec_path is None:
            return None
        spec = dataclasses.replace(self.spec, frames=self.frames.value())
        if self.sky_editors is None:
            return spec
        edited = self.sky_editors.apply(spec).to_dict()
        try:
            return campaign_spec_from_dict(edited, self.spec_path)
        except RetinaError as error:  # the spec file is not at fault: its name left out
            raise RetinaError(str(error).removeprefix(f"{self.spec_path}: ")) from None

    def show_resume_state(self) -> None:
        text = self.out_dir.text().strip()
        try:
            spec = self.run_spec()
        except RetinaError as error:
            spec, refusal = None, f"Start will refuse these settings: {error}"
        else:
            refusal = ""
        words, self.directory_ok = (
            resume_state(Path(text), spec) if spec is not None and text else (refusal, False)
        )
        self.resume_label.setText(words)
        self.show_calibration()

    def show_calibration(self) -> None:
        """The calibration's state, and Start enabled only when it will start."""
        text, ready = calibration_state(self, "A campaign")
        self.calibration_label.setText(text)
        ok = ready and self.directory_ok and not self.tasks.is_busy()
        self.start_button.setEnabled(ok)

    # -- the run -----------------------------------------------------------------------------------

    def start(self) -> None:
        """Run (or resume) the campaign in the worker."""
        bench, calibration = self.workbench.bench, self.workbench.calibration
        try:
            spec = self.run_spec()
        except RetinaError:  # said in the resume line, and Start disabled
            spec = None
        if bench is None or calibration is None or spec is None:
            self.show_calibration()
            return
        out, lock = Path(self.out_dir.text().strip()), self.workbench.device_lock
        kind, allow_other_bench = spec.kind, self.workbench.allow_other_bench

        def work(progress: Progress) -> CampaignSummary:
            progress(0.0, f"frame 0/{spec.frames}")
            if out.is_dir():
                for _, entry in sorted(parse_log(out)[0].items()):
                    self.frame_done.emit(entry, None)

            def frame_logged(entry: dict, pixels: NDArray) -> None:
                self.frame_done.emit(entry, thumbnail(pixels, peak=kind != "moon"))

            def report(done: int, total: int) -> None:
                progress(done / total, f"frame {done}/{total}")

            with lock:
                return run_campaign(
                    bench,
                    calibration,
                    spec,
                    out,
                    progress=report,
                    on_frame=frame_logged,
                    allow_other_bench=allow_other_bench,
                )

        self.summary = None
        self.show_kind(kind)
        self.rows.clear()
        self._fill_table()
        self._done = (0, spec.frames)
        self.status.setText(f"running {spec.frames} frames into {out}")
        self.start_button.setEnabled(False)
        self.tasks.submit(TASK, one_blas_thread(work), self.show_summary, self.failed)

    def show_frame(self, entry: dict, thumb: tuple[NDArray, float] | None) -> None:
        """A frame done (or found in the log): its table row, the p99 plot, the latest image."""
        row = frame_row(entry)
        self.rows[row.frame] = row
        self._done = (len(self.rows), self._done[1])
        self._fill_table()
        if thumb is not None:
            image, scale = thumb
            self.frame_image.setImage(image, autoLevels=True)
            self.frame_image.setRect(0, 0, image.shape[1] / scale, image.shape[0] / scale)
            self.frame_view.setTitle(f"latest camera frame: frame {row.frame}")

    def _fill_table(self) -> None:
        rows = [self.rows[k] for k in sorted(self.rows)]
        self.table.setRowCount(len(rows))
        for i, row in enumerate(rows):
            for column, value in enumerate((str(row.frame), *row.cells)):
                item = QTableWidgetItem(value)
                item.setToolTip(row.stars)
                self.table.setItem(i, column, item)
        step = max(1, math.ceil(len(rows) / 10))  # whole frames on the axes
        points = [(r.frame, r.p99_arcsec) for r in rows if r.p99_arcsec is not None]
        self.p99_curve.setData([p[0] for p in points], [p[1] for p in points])
        if points:
            self.p99_plot.setYRange(0.0, 1.1 * max(p[1] for p in points))
            self.p99_plot.getAxis("bottom").setTickSpacing(step, step)
        solved = [(r.frame, *r.attitude_arcsec) for r in rows if r.attitude_arcsec is not None]
        self.attitude_plots.show_errors(solved)
        self.attitude_plots.per_frame.getAxis("bottom").setTickSpacing(step, step)
        self.show_stars()

    def show_stars(self) -> None:
        """The stars not shown of the selected frame, or of the latest."""
        selected = self.table.selectedItems()
        if selected:
            frame, which = int(self.table.item(selected[0].row(), 0).text()), "selected"
        elif self.rows:
            frame, which = max(self.rows), "latest"
        else:
            self.stars_label.setText("stars not shown: no frame yet")
            return
        self.stars_label.setText(f"frame {frame} ({which}): {self.rows[frame].stars}")

    def show_summary(self, summary: CampaignSummary) -> None:
        self.summary = summary
        self.status.setText(format_summary(summary))
        self.show_calibration()
        self.show_resume_state()

    def failed(self, error: Exception) -> None:
        self.status.setText(f"stopped with {self._done[0]} of {self._done[1]} frames kept")
        self.show_calibration()
        self.show_resume_state()
        self.tasks.failed.emit(TASK, user_message(error))

    def _finished(self, name: str, outcome: str) -> None:
        if name != TASK or outcome != "cancelled":
            return
        done, total = self._done
        self.status.setText(
            f"Cancelled with {done} of {total} frames kept in {self.out_dir.text()}. Press Start "
            "again with the same output directory to resume."
        )
        self.show_calibration()
        self.show_resume_state()

    # -- session and screenshot -------------------------------------------------------------------

    def session_state(self) -> dict[str, Any]:
        return {
            "spec": str(self.spec_path) if self.spec_path else "",
            "frames": self.frames.value(),
            "out_dir": self.out_dir.text(),
            "sky": self.sky_editors.state() if self.sky_editors is not None else {},
        }

    def restore_session(self, state: dict[str, Any]) -> None:
        if state.get("spec") and Path(state["spec"]).is_file():
            self.select_spec(Path(state["spec"]))
        if self.sky_editors is not None and isinstance(state.get("sky"), dict):
            self.sky_editors.restore(state["sky"])
        if isinstance(state.get("frames"), int):
            self.frames.setValue(state["frames"])
        if isinstance(state.get("out_dir"), str) and state["out_dir"]:
            self.out_dir.setText(state["out_dir"])

    def populate(self) -> None:
        """For a screenshot: calibrate if needed, then a short star campaign in a scratch dir."""
        if self.workbench.bench is None:
            return
        self.select_spec(CAMPAIGN_DIR / "stars-subpixel.toml")
        self.frames.setValue(SCREENSHOT_FRAMES)
        self._scratch = tempfile.TemporaryDirectory(prefix="retina-campaign-")
        self.out_dir.setText(str(Path(self._scratch.name) / "stars-subpixel"))
        if self.workbench.calibration is not None:
            self.start()
            return
        calibrate_then(self, "fitted for the campaign", self.start)


def _arcsec(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


register_panel("campaign", "HIL campaign", CampaignPanel)
