"""Tolerance dialog: a run in its worker ends in a report; histograms and the sensitivity table
show what a report holds; the lens panel opens it for its design and refuses a design of thin
lenses with the reason."""

from dataclasses import replace

import pyqtgraph as pg

from retina_gui.core.design.facility import DESIGN_DIR, load_design
from retina_gui.core.tolerance.analysis import ToleranceReport, TrialResult
from retina_gui.core.tolerance.tolerances import Tolerances
from retina_gui.ui.lenses.panel import LensPanel
from retina_gui.ui.lenses.tolerance_dialog import ToleranceDialog
from retina_gui.ui.workbench import Workbench

DESIGN = load_design(DESIGN_DIR / "retina-final.toml")


def result(seed, calibration, compensated, tilt):
    drawn = dict.fromkeys(Tolerances().as_dict(), 0.5) | {"element_tilt_deg": tilt}
    spots = (5.0, 6.0, 10.0, 20.0 + 10 * tilt)
    return TrialResult(seed, 0.1, (0.0, 0.2), spots, 1.0, calibration, compensated, drawn)


def test_a_run_ends_in_the_report_and_a_report_fills_the_plots_and_table(qtbot):
    dialog = ToleranceDialog(DESIGN, 25.0)
    qtbot.addWidget(dialog)
    assert dialog.tolerances() == Tolerances()  # the boxes start at the defaults
    dialog.trials.setValue(1)
    dialog.workers.setValue(1)
    dialog.calibrate.setChecked(False)
    dialog.start()
    assert not dialog.start_button.isEnabled()
    qtbot.waitUntil(lambda: dialog.report is not None, timeout=60000)
    qtbot.waitUntil(dialog.start_button.isEnabled, timeout=5000)
    assert len(dialog.report.trials) == 1 and "worst RMS spot" in dialog.summary.text()
    assert "at least 10 trials" in dialog.message.text()
    # a report of 12 trials: one bar chart per figure, the nominal marked, the table ranked
    trials = [result(k, 1.0 + 0.1 * k, 2.0 + 0.1 * k, tilt=0.05 * k) for k in range(12)]
    trials = [
        replace(t, drawn=t.drawn | {"tilt_deg": 0.4 + 0.01 * (k % 3)})
        for k, t in enumerate(trials)
    ]  # fmt: skip
    report = ToleranceReport(
        "retina-final", 25.0, "cam-25mm", Tolerances(), result(None, 0.9, 1.5, 0.0), trials,
        False, 12.0,
    )  # fmt: skip
    dialog.show_report(report)
    for plot in dialog.plots.values():
        items = plot.getPlotItem().items
        bars = [i for i in items if isinstance(i, pg.BarGraphItem)]
        assert len(bars) == 1 and sum(bars[0].opts["height"]) == 12
        assert any(isinstance(i, pg.InfiniteLine) for i in items)
    first = [dialog.table.item(r, 1).text() for r in range(dialog.table.rowCount())
             if dialog.table.item(r, 0).text().startswith("worst RMS spot")]  # fmt: skip
    assert first[0] == "element_tilt_deg"
    dialog.shutdown()


def test_the_lens_panel_refuses_thin_lenses_for_a_tolerance_analysis(qtbot):
    panel = LensPanel(Workbench())
    qtbot.addWidget(panel)
    qtbot.waitUntil(lambda: panel.catalog is not None, timeout=10000)
    panel.load_bench_design()  # no bench: the paper's thin-lens design
    panel.open_tolerance_analysis()
    assert panel.tolerance_dialog is None
    assert "catalogue part" in panel.banner.text
    panel.select_design_file("retina-final")
    panel.open_tolerance_analysis()
    assert panel.tolerance_dialog is not None
    assert panel.tolerance_dialog.objective_mm == panel.design.camera.focal_mm
    panel.shutdown()  # the dialog's and the panel's workers (its ray trace) end here
