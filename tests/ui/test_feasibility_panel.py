"""Feasibility panel: inputs drive the class map; hover reads it; a click picks a design."""

import numpy as np
import pytest

from retina_gui.core.preliminary.feasibility import DesignClass, FacilityLimits, feasibility_map
from retina_gui.ui.feasibility.panel import FeasibilityPanel, share_text
from retina_gui.ui.workbench import Workbench


@pytest.fixture
def panel(qtbot):
    workbench = Workbench()
    panel = FeasibilityPanel(workbench)
    qtbot.addWidget(panel)
    panel.grid_size.setValue(60)
    panel.recompute()
    qtbot.waitUntil(lambda: panel.map is not None and panel.map.classes.shape == (60, 60))
    yield panel
    panel.shutdown()


def test_map_matches_the_core_and_the_paper_design_is_feasible(panel):
    request = panel.request()
    expected = feasibility_map(
        request.relay_focal_mm, request.collimator_focal_mm, request.fov_deg, FacilityLimits()
    )
    np.testing.assert_array_equal(panel.map.classes, expected.classes)
    assert panel.class_at(82.8, 86.8) is DesignClass.FEASIBLE  # section 4.3's final design
    assert "feasible" in panel.legend.text()


def test_a_shorter_rail_turns_designs_red(panel, qtbot):
    before = panel.map.counts()["length"]
    panel.inputs["rail_max_mm"].setValue(500)  # debounced recomputation
    qtbot.waitUntil(lambda: panel.map.limits.rail_max_mm == 500, timeout=5000)
    after = panel.map.counts()
    assert after["length"] > before
    assert f"rail length {share_text(100 * after['length'] / 3600)}" in panel.legend.text()


def test_a_small_share_never_reads_zero():
    assert [share_text(p) for p in (0.0, 0.04, 0.5, 9.96, 42.3)] == [
        "0%",
        "<0.1%",
        "0.5%",
        "10.0%",
        "42%",
    ]


def test_hover_reads_out_a_click_chooses_and_use_picks(panel, qtbot):
    panel.show_readout(30.0, 200.0)
    assert panel.readout.text() == "f_r = 30.0 mm, f_c = 200.0 mm: gap screen-relay"
    picked = []
    panel.workbench.focal_lengths_picked.connect(lambda *args: picked.append(args))
    assert not panel.use_button.isEnabled()
    assert panel.choose(82.8, 86.8)  # a click: marked on the map, the lenses untouched
    assert picked == [] and panel.use_button.isEnabled()
    assert panel.pick_label.text() == "chosen f_r = 82.8 mm, f_c = 86.8 mm (feasible)"
    panel.use_button.click()  # the explicit action
    assert picked == [(82.8, 86.8)]
    assert panel.pick_label.text() == (
        "in the lens configuration: f_r = 82.8 mm, f_c = 86.8 mm (feasible)"
    )
    panel.pick(1000.0, 1000.0)  # outside the map: nothing happens
    assert panel.picked == (82.8, 86.8) and len(picked) == 1


def test_an_empty_range_is_reported_not_raised(panel):
    panel.inputs["fr_min_mm"].setValue(300)
    panel.recompute()
    assert "f_r range is empty" in panel.banner.text


def test_session_state_round_trips(panel, qtbot):
    panel.inputs["min_gap_mm"].setValue(80)
    state = panel.session_state()
    other = FeasibilityPanel(Workbench())
    qtbot.addWidget(other)
    other.restore_session(state)
    assert other.inputs["min_gap_mm"].value() == 80 and other.grid_size.value() == 60
    other.shutdown()
