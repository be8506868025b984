"""Bench alignment panel on the simulated bench: targets, moves, guided manual stages, checks."""

from contextlib import closing

import numpy as np
import pytest

from hardware.drivers.manual_stage import ManualStage
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.alignment import predicted_magnification_error_pct
from retina_gui.core.centring import sensor_border_px
from retina_gui.core.imaging.display_patterns import render_pattern
from retina_gui.core.storage.session_log import read_session_log
from retina_gui.ui.alignment.panel import AlignmentPanel
from retina_gui.ui.common.operator_prompt import GuiOperatorPrompt
from retina_gui.ui.workbench import Workbench


@pytest.fixture
def panel(qtbot, sim_bench, tmp_path):
    panel = AlignmentPanel(Workbench(sim_bench, log_dir=tmp_path))
    qtbot.addWidget(panel)
    yield panel
    panel.shutdown()


def cell(panel, name, column):
    for row in range(panel.table.rowCount()):
        if panel.table.item(row, 0).text() == name:
            return panel.table.item(row, column).text()
    raise KeyError(name)


def _row(panel, name):
    return next(r for r in range(panel.table.rowCount()) if panel.table.item(r, 0).text() == name)


def measure(panel, qtbot):
    before = panel.measurement
    panel.measure()
    qtbot.waitUntil(lambda: panel.measurement is not before, timeout=20000)
    return panel.measurement


def test_targets_come_from_the_design_and_match_the_bench(panel, qtbot):
    qtbot.waitUntil(lambda: len(panel.positions) == 6, timeout=5000)  # read in a worker
    targets = panel.workbench.bench.settings["paraxial_targets_mm"]
    for name, value in targets.items():
        assert float(cell(panel, name, 2)) == pytest.approx(value, abs=0.02)
        assert abs(float(cell(panel, name, 4))) <= 0.02


def test_moving_a_stage_updates_its_difference(panel, qtbot):
    relay = panel.workbench.bench.stages["relay"]
    target = panel.targets_mm()["relay"]
    relay.move_to(target + 1.5)  # moved behind the panel's back: the poll must notice
    relay.wait()
    qtbot.waitUntil(lambda: cell(panel, "relay", 4) == "+1.50", timeout=5000)
    prediction = panel.prediction.text()
    _, report = panel.design()
    lenses = (float(report.collimator.focal_mm), float(report.relay.focal_mm))
    positions = {name: stage.position_mm for name, stage in panel.workbench.bench.stages.items()}
    expected = predicted_magnification_error_pct(
        positions, panel.targets_mm(), *lenses, report.principal_offsets_mm()
    )
    assert expected < -0.5  # 1.5 mm on the relay shrinks the image by about 1.4 %
    assert (
        f"magnification error of the stages as they stand, against this design's targets: "
        f"{expected:+.2f} %" in prediction
    )
    assert "up to 1.5 mm from the targets" in prediction  # a distance to the design, said so
    panel.move_to_target("relay")
    qtbot.waitUntil(lambda: abs(float(cell(panel, "relay", 4))) < 0.01, timeout=5000)
    assert relay.position_mm == pytest.approx(target)


def test_a_measurement_is_marked_stale_once_a_stage_moves(panel, qtbot):
    qtbot.waitUntil(lambda: len(panel.positions) == 6, timeout=5000)
    measure(panel, qtbot)
    assert not panel.detail.text().startswith("STALE")
    styles = {key: label.styleSheet() for key, label in panel.values.items()}
    relay = panel.workbench.bench.stages["relay"]
    relay.move_to(relay.position_mm + 0.02)  # within the tolerance: still the same bench
    relay.wait()
    qtbot.wait(1200)
    assert not panel.detail.text().startswith("STALE")
    relay.move_to(relay.position_mm + 2.0)
    relay.wait()
    qtbot.waitUntil(lambda: panel.detail.text().startswith("STALE"), timeout=5000)
    assert "the relay stage moved by +2.02 mm since this measurement" in panel.detail.text()
    assert all(label.styleSheet() != styles[key] for key, label in panel.values.items())
    measure(panel, qtbot)  # measured again where the stage is now: current
    assert not panel.detail.text().startswith("STALE")


def test_measured_magnification_error_has_the_sign_and_size_of_a_known_offset(panel, qtbot):
    nominal = measure(panel, qtbot)
    assert nominal.matched_dots >= 62  # a dot at the screen's edge may miss the sensor
    relay = panel.workbench.bench.stages["relay"]
    targets = panel.targets_mm()
    panel.move_stage("relay", targets["relay"] + 2.0)
    qtbot.waitUntil(lambda: abs(float(cell(panel, "relay", 4)) - 2.0) < 1e-6, timeout=5000)
    offset = measure(panel, qtbot)
    positions = {name: stage.position_mm for name, stage in panel.workbench.bench.stages.items()}
    _, report = panel.design()
    lenses = (float(report.collimator.focal_mm), float(report.relay.focal_mm))
    predicted = predicted_magnification_error_pct(
        positions, targets, *lenses, report.principal_offsets_mm()
    )
    change = offset.magnification_error_pct - nominal.magnification_error_pct
    assert predicted < -1.5 and change < 0
    assert change == pytest.approx(predicted, rel=0.1)
    assert f"{offset.magnification_error_pct:+.2f} %" in panel.values["magnification"].text()
    assert "f6c6c4" in panel.values["magnification"].styleSheet()  # red: far outside 0.5 %
    assert offset.spot_sigma_px > nominal.spot_sigma_px  # defocused as well
    relay.move_to(targets["relay"])


def test_everything_set_and_measured_is_in_the_log_file(panel, qtbot):
    panel.move_stage("camera", panel.targets_mm()["camera"] + 3.0)
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=5000)
    measure(panel, qtbot)
    header, events = read_session_log(panel.workbench.log.path)
    names = [event["event"] for event in events]
    assert "stage_set" in names and "alignment_measured" in names
    moved = next(e for e in events if e["event"] == "stage_set")
    assert moved["stage"] == "camera" and moved["position_mm"] == pytest.approx(
        panel.targets_mm()["camera"] + 3.0
    )
    assert "alignment_measured" in panel.log_view.toPlainText()


def test_a_manual_stage_is_set_by_the_operator_through_the_prompt(panel, qtbot):
    asked = []

    def operator_answers(stage, target_mm, deliver):
        asked.append((stage, target_mm))
        deliver(round(target_mm, 1))  # read on the scale to 0.1 mm

    prompt = GuiOperatorPrompt(panel, asker=operator_answers)
    bench = panel.workbench.bench
    old = bench.stages["collimator"]
    start = old.limits_mm[0] + 4.0  # somewhere inside the stage's travel, off its target
    bench.stages["collimator"] = ManualStage("collimator", old.limits_mm, start, start, prompt)
    panel.attach_bench()
    qtbot.waitUntil(lambda: panel.positions.get("collimator") == start, timeout=5000)
    target = panel.targets_mm()["collimator"]
    assert cell(panel, "collimator", 1) == "manual"
    assert panel.table.cellWidget(_row(panel, "collimator"), 5).text() == "Set by hand…"
    panel.move_to_target("collimator")
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=5000)
    assert asked == [("collimator", pytest.approx(target))]
    assert float(cell(panel, "collimator", 3)) == pytest.approx(round(target, 1))
    assert abs(float(cell(panel, "collimator", 4))) < 0.06


def test_an_operator_cancel_is_reported_not_raised(panel, qtbot):
    prompt = GuiOperatorPrompt(panel, asker=lambda stage, target, deliver: deliver(None))
    bench = panel.workbench.bench
    old = bench.stages["camera"]
    bench.stages["camera"] = ManualStage("camera", old.limits_mm, old.position_mm, 0.0, prompt)
    panel.attach_bench()
    panel.move_to_target("camera")
    qtbot.waitUntil(lambda: panel.banner.text != "", timeout=5000)
    assert "the operator cancelled the move" in panel.banner.text


def test_display_aids_reach_the_display(panel, qtbot):
    display = panel.workbench.bench.display
    panel.aid.setCurrentText("edge markers")
    expected = render_pattern("edge markers", display.width, display.height, display.bit_depth)
    qtbot.waitUntil(lambda: np.array_equal(display.current_frame(), expected), timeout=5000)


def test_centring_moves_the_screen_mount_until_the_whole_sensor_sees_the_screen(panel, qtbot):
    bench = panel.workbench.bench
    border = sensor_border_px(bench.camera.width, bench.camera.height, step=8)
    before = truth.camera_to_screen(bench, border)
    assert before[:, 1].max() > bench.display.height - 0.5  # seed 1: past the screen's edge
    assert panel.centre_button.isEnabled()
    panel.centre_button.click()
    qtbot.waitUntil(lambda: "screen centred" in panel.centring.text(), timeout=30000)
    mount = [bench.stages[role].position_mm for role in ("screen_x", "screen_y")]
    assert mount == pytest.approx([-0.01, 0.30], abs=0.03)  # what the truth's border needs
    seen = truth.camera_to_screen(bench, border)
    assert seen.min() > 0 and np.all(seen.max(axis=0) < [1919, 1199])  # all of it, inside
    assert "#c8f0c8" in panel.centring.styleSheet()
    assert f"screen_y {mount[1]:+.3f} mm" in panel.centring.text()
    assert float(cell(panel, "screen_y", 3)) == pytest.approx(mount[1], abs=0.01)
    _, events = read_session_log(panel.workbench.log.path)
    centred = next(e for e in events if e["event"] == "screen_centred")
    assert centred["spare_mm"] > 0.1 and centred["steps"] <= 3


def test_a_bench_without_a_screen_mount_cannot_be_centred_and_says_so(qtbot):
    with closing(load_bench("sim-paraxial", seed=1)) as bench:
        panel = AlignmentPanel(Workbench(bench))
        qtbot.addWidget(panel)
        try:
            assert not panel.centre_button.isEnabled()
            assert "no screen mount axes (screen_x, screen_y)" in panel.centring.text()
        finally:
            panel.shutdown()


def test_focusing_brings_a_defocused_screen_stage_back_within_the_spot_tolerance(panel, qtbot):
    screen = panel.workbench.bench.stages["screen"]
    start = screen.position_mm
    screen.move_to(start + 1.2)
    screen.wait()
    panel.focus_button.click()
    qtbot.waitUntil(lambda: "screen stage focused" in panel.focusing.text(), timeout=60000)
    # back near the design's focus (seed 1's mounting errors move the best one by ~0.3 mm; the
    # truth grades the position in test_focusing)
    assert abs(screen.position_mm - start) < 0.5
    assert "#c8f0c8" in panel.focusing.styleSheet()  # within the 3 px spot tolerance
    assert f"{screen.position_mm:.3f} mm" in panel.focusing.text()
