"""Design search dialog: its inputs and estimate, a tiny search, saving and the lens panel hand-off.

One tiny search (two parts, two-lens groups, 25 work items) runs once for the module; the tests
that need a result read it from that dialog.
"""

import threading
import time

import pytest
from PySide6.QtCore import QEventLoop, Qt, QTimer

from retina_gui.core.design.catalog import bundled_catalog
from retina_gui.core.design.facility import load_design
from retina_gui.core.design.search import group_options
from retina_gui.core.errors import RetinaError
from retina_gui.ui.lenses import panel as lens_panel
from retina_gui.ui.lenses import search_dialog
from retina_gui.ui.lenses.panel import LensPanel
from retina_gui.ui.lenses.search_dialog import DesignSearchDialog, group_text, work_items
from retina_gui.ui.workbench import Workbench

TINY_PARTS = ("AC508-150-A", "AC508-200-A")
SEARCH_TIMEOUT_MS = 60000


@pytest.fixture(scope="module")
def catalog():
    # the lenses to their full diameters: at their clear apertures no pair of the two tiny
    # parts is feasible, and these tests are of the dialog, not of the parts
    return bundled_catalog().full_apertures()


def check_only(dialog: DesignSearchDialog, parts) -> None:
    dialog.filter_edit.clear()
    dialog.check_shown(False)
    for part in parts:
        item = dialog.parts_list.findItems(part, Qt.MatchFlag.MatchExactly)[0]
        item.setCheckState(Qt.CheckState.Checked)


def set_tiny(dialog: DesignSearchDialog) -> None:
    check_only(dialog, TINY_PARTS)
    for box, value in (
        (dialog.relay_min, 2),
        (dialog.relay_max, 2),
        (dialog.collimator_min, 2),
        (dialog.collimator_max, 2),
        (dialog.shortlist, 2),
        (dialog.refine, 1),
        (dialog.evaluations, 4),
    ):
        box.setValue(value)


@pytest.fixture(scope="module")
def searched(qapp, catalog):
    """A dialog after the tiny search, its estimate before starting and its progress reports."""
    dialog = DesignSearchDialog(catalog)
    set_tiny(dialog)
    estimate = dialog.estimate.text()
    reports, outcomes = [], []
    dialog.tasks.progress.connect(lambda _name, fraction, text: reports.append((fraction, text)))
    dialog.tasks.finished.connect(lambda _name, outcome: outcomes.append(outcome))
    loop = QEventLoop()
    dialog.tasks.finished.connect(loop.quit)
    QTimer.singleShot(SEARCH_TIMEOUT_MS, loop.quit)
    dialog.start_button.click()
    loop.exec()
    assert outcomes == ["done"], dialog.message.text()
    yield dialog, estimate, reports
    dialog.shutdown()
    dialog.deleteLater()


@pytest.fixture
def dialog(qtbot, catalog):
    dialog = DesignSearchDialog(catalog)
    qtbot.addWidget(dialog)
    yield dialog
    dialog.shutdown()


def test_a_tiny_search_ranks_its_candidates_with_the_best_selected(searched):
    dialog, estimate, reports = searched
    result = dialog.result
    assert result.evaluated == 25
    assert "<b>25</b> work items: 20 groups screened + 4 pairs (at most) + 1 refinements" in (
        estimate
    )
    assert reports[-1][0] == 1.0 and reports[-1][1].startswith("refinement 1/1")
    fractions = [fraction for fraction, _ in reports]
    assert fractions == sorted(fractions)  # the bar never goes back
    # by time, not by items: the screening (20 of 25 items) is a small part of the work
    screened = next(f for f, text in reports if text.startswith("screening 20/20"))
    assert screened < 0.5
    assert dialog.progress.bar.value() == 100
    assert dialog.table.rowCount() == len(result.ranked) == 5
    row = dialog.table.selectionModel().selectedRows()[0].row()
    assert dialog.rows[row] is result.best is dialog.chosen
    texts = [dialog.table.item(row, c).text() for c in range(dialog.table.columnCount())]
    assert texts[0] == group_text(result.best.relay)
    assert texts[1] == group_text(result.best.collimator)
    assert texts[4] == f"{result.best.worst_rms_um:.1f}"
    worst_25, worst_50 = (result.best.rms_um[:4], result.best.rms_um[4:])
    assert texts[5:] == [f"{max(worst_25):.1f}", f"{max(worst_50):.1f}", "yes"]
    assert dialog.table.horizontalHeaderItem(5).text() == "25 mm (µm)"
    assert [dialog.table.item(r, 7).text() for r in range(5)] == ["yes"] + ["no"] * 4


def test_use_in_lens_panel_fills_the_tables_and_seeds_the_focus_with_the_notes(
    searched, qtbot, monkeypatch
):
    traced = []

    def record(design, *args, **kwargs):
        traced.append(design)
        raise RetinaError("recorded")

    monkeypatch.setattr(lens_panel, "focus_facility", record)
    panel = LensPanel(Workbench())
    qtbot.addWidget(panel)
    panel.search_button.click()
    assert "still loading" in panel.banner.text and panel.search_dialog is None
    qtbot.waitUntil(lambda: panel.catalog is not None, timeout=10000)
    panel.search_button.click()
    result = searched[0].result
    panel.search_dialog.show_result(result)
    panel.search_dialog.use_button.click()

    best = result.best
    for table, group in (
        (panel.relay_table, best.relay),
        (panel.collimator_table, best.collimator),
    ):
        assert [table.item(r, 0).text() for r in range(table.rowCount())] == list(group.parts)
        gaps = [float(table.item(r, 3).text()) for r in range(table.rowCount() - 1)]
        assert gaps == pytest.approx(group.gaps_mm, abs=1e-4)
    assert panel.kept_design.notes == result.design().notes
    assert panel.kept_design.notes["screen_shifts_mm"] == [
        round(v, 3) for v in best.screen_shifts_mm
    ]
    qtbot.waitUntil(lambda: bool(traced), timeout=10000)
    assert traced[-1].notes == result.design().notes
    assert traced[-1].relay.parts == best.relay.parts

    count = len(traced)
    panel.relay_table.item(0, 3).setText("7.5")  # other groups: the search's seed no longer applies
    qtbot.waitUntil(lambda: len(traced) > count, timeout=10000)
    assert traced[-1].notes == {}
    panel.shutdown()


def test_saving_writes_a_design_file_that_loads_back(searched, tmp_path):
    dialog = searched[0]
    best_row = dialog.rows.index(dialog.result.best)
    try:
        for row in (best_row, (best_row + 1) % len(dialog.rows)):
            dialog.table.selectRow(row)
            dialog.save_design_to(tmp_path / f"row-{row}.toml")
            loaded = load_design(tmp_path / f"row-{row}.toml")
            chosen = dialog.rows[row]
            assert loaded.name == f"row-{row}"
            for saved, group in (
                (loaded.relay, chosen.relay),
                (loaded.collimator, chosen.collimator),
            ):
                assert saved.parts == group.parts
                assert saved.gaps_mm == pytest.approx(group.gaps_mm, abs=1e-6)
            assert loaded.notes["worst_rms_um"] == round(chosen.worst_rms_um, 3)
            assert loaded.notes["parts_searched"] == list(TINY_PARTS)
            assert f"Saved {tmp_path / f'row-{row}.toml'}" in dialog.message.text()
    finally:
        dialog.table.selectRow(best_row)


def test_cancel_at_the_first_progress_report_ends_without_a_result(dialog, qtbot):
    assert dialog.checked_parts() == tuple(dialog.catalog.parts("AC508-"))  # the default search
    outcomes = []
    dialog.tasks.progress.connect(lambda *_: dialog.progress.cancel_button.click())
    dialog.tasks.finished.connect(lambda _name, outcome: outcomes.append(outcome))
    dialog.start_button.click()
    assert not dialog.start_button.isEnabled()
    qtbot.waitUntil(lambda: bool(outcomes), timeout=20000)
    assert outcomes == ["cancelled"]
    assert dialog.result is None and dialog.table.rowCount() == 0
    assert dialog.message.text() == (
        "The design search was cancelled before any pair was traced; no result."
    )
    assert dialog.start_button.isEnabled() and not dialog.use_button.isEnabled()


def test_bad_inputs_disable_start_and_say_why(dialog):
    assert dialog.start_button.isEnabled()
    dialog.uncheck_button.click()
    assert not dialog.start_button.isEnabled()
    assert dialog.estimate.text() == "Cannot start: check at least one catalogue part to search."
    check_only(dialog, TINY_PARTS)
    assert dialog.start_button.isEnabled()
    dialog.objectives.setText("25, x")
    assert not dialog.start_button.isEnabled()
    assert "objectives: 'x' is not a positive number" in dialog.estimate.text()
    dialog.objectives.setText("25, -50")
    assert "'-50' is not a positive number" in dialog.estimate.text()
    dialog.objectives.setText("25, 50")
    dialog.collimator_min.setValue(3)
    assert not dialog.start_button.isEnabled()
    assert "collimator lenses: the minimum 3 is above the maximum 2" in dialog.estimate.text()
    dialog.collimator_max.setValue(3)
    assert dialog.start_button.isEnabled()


def test_the_estimate_counts_the_work_items_the_search_will_run(dialog):
    dialog.uncheck_button.click()
    dialog.filter_edit.setText("ac508-1")
    dialog.check_button.click()
    parts = tuple(dialog.catalog.parts("AC508-1"))
    assert dialog.checked_parts() == parts and len(parts) == 4
    dialog.shortlist.setValue(5)
    dialog.refine.setValue(3)
    relays = len(group_options(parts, 1, 3, True))
    collimators = len(group_options(parts, 1, 2, True))
    assert work_items(dialog.space()).total == relays + collimators + 5**2 + 3
    assert f"<b>{relays + collimators + 28:,}</b> work items" in dialog.estimate.text()
    dialog.both_orientations.setChecked(False)  # the label follows every input
    single = len(group_options(parts, 1, 3, False)) + len(group_options(parts, 1, 2, False))
    assert f"<b>{single + 28:,}</b> work items: {single:,} groups screened" in (
        dialog.estimate.text()
    )


def test_a_running_search_never_stalls_the_event_loop(dialog, qtbot, heartbeat):
    set_tiny(dialog)
    dialog.refine.setValue(0)  # screening and pairing: the bulk of a real search's work items
    outcomes = []
    dialog.tasks.finished.connect(lambda _name, outcome: outcomes.append(outcome))
    heartbeat.start()
    dialog.start_button.click()
    qtbot.waitUntil(lambda: bool(outcomes), timeout=SEARCH_TIMEOUT_MS)
    # a fast search can end within the beats the heartbeat needs to judge: it beats on a while
    qtbot.waitUntil(lambda: len(heartbeat.beats) > 60, timeout=10000)
    heartbeat.assert_no_stall()
    assert outcomes == ["done"] and dialog.table.rowCount() > 0


def test_the_focal_length_preference_reaches_the_search(dialog):
    assert dialog.space().prefer_within == pytest.approx(0.1)  # the search's own default
    dialog.prefer_within.setValue(0.0)
    assert dialog.space().prefer_within == 0.0  # the smallest worst spot wins outright


def test_cancel_while_refining_keeps_the_ranked_pairs_and_says_cancelling(dialog, qtbot):
    set_tiny(dialog)
    dialog.evaluations.setValue(60)  # a refinement long enough to be cancelled in
    outcomes, labels, times = [], [], {}

    def on_progress(_name, _fraction, text):
        if text.startswith("pairing 4/4") and dialog.progress.cancel_button.isEnabled():
            times["clicked"] = time.monotonic()
            dialog.progress.cancel_button.click()
            labels.append(dialog.progress.label.text())

    def on_finished(_name, outcome):
        times["ended"] = time.monotonic()
        outcomes.append(outcome)

    dialog.tasks.progress.connect(on_progress)
    dialog.tasks.finished.connect(on_finished)
    dialog.start_button.click()
    qtbot.waitUntil(lambda: bool(outcomes), timeout=SEARCH_TIMEOUT_MS)
    assert labels and labels[0].startswith("cancelling design search")
    assert times["ended"] - times["clicked"] < 1.0  # within a spot trace, not a refinement
    assert outcomes == ["cancelled"] and dialog.result is not None
    assert not dialog.result.complete and dialog.table.rowCount() == 4  # the traced pairs
    assert dialog.message.text().startswith("Cancelled: ranked from what was done; 24 work")
    assert dialog.use_button.isEnabled() and dialog.start_button.isEnabled()


def test_the_fov_range_reaches_the_search_on_its_worker(dialog, qtbot, monkeypatch):
    assert dialog.space().fov_deg == (4.0, 22.0)  # the search's own default (paper section 4.2)
    received = []

    def search(space, *args, **kwargs):
        received.append((space, threading.current_thread() is threading.main_thread()))
        raise RetinaError("recorded")

    monkeypatch.setattr(search_dialog, "design_search", search)
    set_tiny(dialog)
    dialog.fov_min.setValue(5.5)
    dialog.fov_max.setValue(18.0)
    assert "work items" in dialog.estimate.text() and dialog.start_button.isEnabled()
    dialog.start_button.click()
    qtbot.waitUntil(lambda: dialog.start_button.isEnabled(), timeout=10000)
    assert [(space.fov_deg, on_main) for space, on_main in received] == [((5.5, 18.0), False)]
    assert dialog.message.text() == "The design search failed: recorded"


def test_a_bad_fov_range_is_refused_with_what_to_fix(dialog, monkeypatch):
    monkeypatch.setattr(search_dialog, "design_search", pytest.fail)  # never reached
    for low, high in ((20.0, 10.0), (12.0, 12.0)):
        dialog.fov_min.setValue(low)
        dialog.fov_max.setValue(high)
        expected = (
            f"camera FoV: the minimum {low:g}° must be below the maximum {high:g}°; lower the "
            "minimum or raise the maximum"
        )
        assert not dialog.start_button.isEnabled()
        assert dialog.estimate.text() == f"Cannot start: {expected}."
        dialog.start()  # as if clicked: a message, no traceback and no search
        assert dialog.message.text() == f"Cannot start: {expected}."
        assert dialog.tasks.is_busy() is False
    # the boxes hold only what the CLI's --fov-min/--fov-max accept: inside (0, 180) degrees
    dialog.fov_min.setValue(0.0)
    dialog.fov_max.setValue(180.0)
    assert 0 < dialog.fov_min.value() < dialog.fov_max.value() < 180
    assert dialog.space().fov_deg == (dialog.fov_min.value(), dialog.fov_max.value())
    assert dialog.start_button.isEnabled()
