"""Lens configuration panel: edits drive the computed layout, picks and presets fill it."""

from dataclasses import replace
from pathlib import Path

import pytest
from PySide6.QtCore import Qt

from hardware.profile import load_bench
from retina_gui.core.design.configuration import LensElement, catalog_element
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    build_facility,
    focus_facility,
    load_design,
    save_design,
    spot_table,
)
from retina_gui.core.design.tracer import gauss_pupil
from retina_gui.core.preliminary.lens_systems import two_lens_focal_mm
from retina_gui.ui.lenses.panel import LensPanel
from retina_gui.ui.workbench import Workbench

COARSE = gauss_pupil(1, 4)  # the fewest pupil rays the quadrature takes


@pytest.fixture
def panel(qtbot):
    panel = LensPanel(Workbench())
    qtbot.addWidget(panel)
    yield panel
    panel.shutdown()


def test_starts_on_the_paper_design_and_publishes_it(panel):
    design, report = panel.workbench.design
    assert float(report.relay.focal_mm) == pytest.approx(82.8)
    assert float(report.collimator.focal_mm) == pytest.approx(86.8)
    assert "feasible, no vignetting" in panel.verdict.text()
    assert f"relay <b>{report.stage_targets_mm['relay']:.2f}</b> mm" in panel.results.text()


def test_editing_the_relay_focal_length_moves_the_relay_target(panel):
    m = panel.report.magnification
    panel.relay_table.item(0, 1).setText("100")
    assert panel.report.stage_targets_mm["relay"] == pytest.approx(100 * (1 - 1 / m))
    assert panel.report.magnification == pytest.approx(m)  # M depends on f_c and the FoV only
    assert "relay <b>" + f"{100 * (1 - 1 / m):.2f}" in panel.results.text()


def test_a_second_collimator_lens_changes_the_equivalent_focal_length(panel):
    panel.collimator_table.add_lens(LensElement(200.0, 25.4))
    assert float(panel.report.collimator.focal_mm) == pytest.approx(two_lens_focal_mm(86.8, 200, 5))
    assert "f = " + f"{two_lens_focal_mm(86.8, 200, 5):.2f}" in panel.results.text()


def test_a_picked_design_fills_the_lens_lists(panel):
    panel.workbench.pick_focal_lengths(70.0, 60.0)
    assert panel.relay_table.item(0, 1).text() == "70"
    assert float(panel.report.collimator.focal_mm) == pytest.approx(60.0)


def test_camera_preset_sets_the_fov_and_custom_edits_switch_to_custom(panel, qtbot):
    panel.camera_preset.setCurrentText("cam-50mm")
    fov_50 = panel.report.fov_deg
    assert panel.camera_focal.value() == pytest.approx(50.0, rel=0.2)
    panel.camera_focal.setValue(panel.camera_focal.value() / 2)
    assert panel.camera_preset.currentText() == "custom"
    assert panel.report.fov_deg > 1.8 * fov_50


def test_a_bad_cell_is_reported_in_the_banner(panel):
    panel.relay_table.item(0, 2).setText("wide")
    assert "relay lens 1: radius (mm) 'wide' is not a number" in panel.banner.text
    assert "not valid" in panel.verdict.text()


def test_envelope_is_computed_in_a_worker(panel, qtbot):
    qtbot.waitUntil(lambda: panel.envelope_image.image is not None, timeout=10000)
    assert panel.envelope_image.image.shape == (93, 81)


def test_session_state_round_trips(panel, qtbot):
    panel.relay_table.item(0, 1).setText("90")
    other = LensPanel(Workbench())
    qtbot.addWidget(other)
    panel.camera_placement.setCurrentText("best focus")
    other.restore_session(panel.session_state())
    assert float(other.report.relay.focal_mm) == pytest.approx(90.0)
    assert other.camera_placement.currentText() == "best focus"
    other.shutdown()


def test_bench_design_targets_agree_with_the_bench_profile(qtbot, sim_bench):
    panel = LensPanel(Workbench(sim_bench))
    qtbot.addWidget(panel)
    targets = sim_bench.settings["paraxial_targets_mm"]
    report = panel.report
    for role in ("relay", "collimator", "camera"):
        expected = targets[role] - targets["screen"]
        assert report.stage_targets_mm[role] - report.stage_targets_mm["screen"] == pytest.approx(
            expected, abs=0.5
        ), role
    panel.shutdown()


def test_a_design_file_fills_the_lists_and_is_ray_traced(panel, qtbot):
    panel.select_design_file("retina-final")
    traced = load_design(DESIGN_DIR / "retina-final.toml")
    parts = [panel.relay_table.item(r, 0).text() for r in range(panel.relay_table.rowCount())]
    assert tuple(parts) == traced.relay.parts
    # the numbers are the thick lenses' that the tracer places
    camera = panel.design.camera
    same = replace(
        traced,
        sensor_height_mm=camera.sensor_height_mm,
        screen_height_mm=panel.design.screen_height_mm,
    )
    model = build_facility(same, camera.focal_mm, camera.f_number)
    report = panel.report
    assert float(report.relay.focal_mm) == pytest.approx(model.relay_focal_mm, abs=0.01)
    assert float(report.collimator.focal_mm) == pytest.approx(model.collimator_focal_mm, abs=0.01)
    for role, z in (
        ("relay", model.relay_z_mm),
        ("collimator", model.collimator_z_mm),
        ("camera", model.camera_z_mm),
    ):
        assert report.stage_targets_mm[role] == pytest.approx(z, abs=0.1), role
        assert f"{role} <b>{z:.2f}</b> mm" in panel.results.text()
    assert f"f = {model.relay_focal_mm:.2f} mm" in panel.results.text()
    qtbot.waitUntil(
        lambda: "RMS radius by screen height" in panel.spots_label.text(), timeout=30000
    )
    rows = spot_table(focus_facility(same, camera.focal_mm, camera.f_number))
    for row in rows:
        assert f"{row['screen_mm']:g} mm {row['rms_um']:.1f} µm" in panel.spots_label.text()
    legend = [label.text for _, label in panel.spots_plot.getPlotItem().legend.items]
    assert legend == ["486.1 nm", "587.6 nm", "656.3 nm"]  # one entry per wavelength
    panel.relay_table.item(0, 0).setText("")  # a lens without a part: no trace
    assert panel.spots_label.text() == "ray tracing needs a catalogue part for every lens"


def test_a_typed_catalogue_part_enters_as_its_prescription(panel):
    panel.relay_table.item(0, 0).setText("AC508-100-A")
    lens = catalog_element("AC508-100-A")
    focal_cell = panel.relay_table.item(0, 1)
    assert focal_cell.text() == f"{lens.focal_mm:g}"
    assert not focal_cell.flags() & Qt.ItemFlag.ItemIsEditable
    relay = panel.report.relay
    assert float(relay.focal_mm) == pytest.approx(lens.focal_mm)
    front = panel.report.principal_planes_mm["relay"][0]
    assert front - panel.report.stage_targets_mm["relay"] == pytest.approx(
        float(relay.front_principal_mm)
    )
    assert abs(float(relay.front_principal_mm)) > 1.0  # an achromat's plane is not its vertex
    panel.relay_table.item(0, 0).setText("AC508-101-A")
    assert "relay lens 1: unknown lens 'AC508-101-A'" in panel.banner.text
    panel.relay_table.item(0, 0).setText("")  # no part: a thin lens of the shown focal length
    assert panel.relay_table.item(0, 1).flags() & Qt.ItemFlag.ItemIsEditable
    assert float(panel.report.relay.focal_mm) == pytest.approx(float(f"{lens.focal_mm:g}"))
    assert float(panel.report.relay.front_principal_mm) == 0.0


def test_a_single_lens_bench_starts_without_a_relay(qtbot):
    bench = load_bench("sim-single-lens", seed=1)
    panel = LensPanel(Workbench(bench))
    qtbot.addWidget(panel)
    try:
        assert panel.relay_table.rowCount() == 0
        assert panel.report.relay is None
        assert panel.report.stage_targets_mm["collimator"] == pytest.approx(
            bench.settings["paraxial_targets_mm"]["collimator"]
            - bench.settings["paraxial_targets_mm"]["screen"],
            abs=0.5,
        )
        assert "collimator-only facility" in panel.results.text()
    finally:
        panel.shutdown()
        bench.close()


def test_best_focus_fits_the_camera_and_moves_its_stage_target(panel, qtbot):
    panel.pupil = panel.drawn_pupil = COARSE  # few rays: the test is of the panel
    panel.select_design_file("retina-final")
    qtbot.waitUntil(
        lambda: "RMS radius by screen height" in panel.spots_label.text(), timeout=30000
    )
    least_vignetting = panel.report
    camera = panel.design.camera
    traced = replace(
        load_design(DESIGN_DIR / "retina-final.toml"),
        sensor_height_mm=camera.sensor_height_mm,
        screen_height_mm=panel.design.screen_height_mm,
    )
    worst_least = max(
        row["rms_um"]
        for row in spot_table(
            focus_facility(traced, camera.focal_mm, camera.f_number, pupil=COARSE), pupil=COARSE
        )
    )
    assert f"worst {worst_least:.1f} µm" in panel.spots_label.text()
    assert least_vignetting.camera_shift_mm == 0.0

    panel.camera_placement.setCurrentText("best focus")
    qtbot.waitUntil(lambda: "camera pupil moved" in panel.spots_label.text(), timeout=60000)
    model = focus_facility(
        traced, camera.focal_mm, camera.f_number, pupil=COARSE, camera="best", criterion="worst"
    )
    worst_best = max(row["rms_um"] for row in spot_table(model, pupil=COARSE))
    print(
        f"worst spot {worst_least:.1f} -> {worst_best:.1f} um, "
        f"camera {model.camera_shift_mm:+.2f} mm"
    )
    assert worst_best < worst_least - 5.0  # the field edge comes down towards the paper's
    assert f"worst {worst_best:.1f} µm" in panel.spots_label.text()
    shift = model.camera_shift_mm
    assert 5.0 < shift < 30.0  # inside the vignetting limit, towards the collimator's far side
    # the panel traces the gaps its tables show (6 significant digits): a micrometre apart
    assert panel.report.camera_shift_mm == pytest.approx(shift, abs=1e-3)
    # the targets carry the traced placement: the camera's shift and the screen's focus
    moved = panel.report.camera_shift_mm + panel.report.focus_shift_mm
    before = least_vignetting.focus_shift_mm
    assert panel.report.stage_targets_mm["camera"] == pytest.approx(
        least_vignetting.stage_targets_mm["camera"] - before + moved
    )
    # the tracer's pupil, screen focus included (the lenses and camera moved by it)
    assert panel.workbench.design[1].stage_targets_mm["camera"] == pytest.approx(
        model.camera_z_mm, abs=0.1
    )
    assert f"camera target moved {shift:+.2f} mm" in panel.results.text()
    # the extremal rays are cast again from the moved pupil: more of the lenses used, none
    # vignetted (the fit stays inside camera_range_mm)
    assert least_vignetting.lens_usage_pct < panel.report.lens_usage_pct <= 100.0 + 1e-6
    assert f"L%max = {panel.report.lens_usage_pct:.1f} %" in panel.results.text()
    refocused = panel.report.focus_shift_mm - least_vignetting.focus_shift_mm  # the new fit's
    assert panel.report.stage_targets_mm["screen"] == least_vignetting.stage_targets_mm["screen"]
    for role in ("relay", "collimator"):
        assert panel.report.stage_targets_mm[role] == pytest.approx(
            least_vignetting.stage_targets_mm[role] + refocused
        )

    panel.camera_placement.setCurrentText("least vignetting")  # back: until the fit arrives,
    base = panel.base_report  # the paraxial targets, then the focused ones again
    assert panel.report.stage_targets_mm["camera"] == base.stage_targets_mm["camera"]
    qtbot.waitUntil(lambda: panel.report.focus_shift_mm != 0.0, timeout=30000)
    assert panel.report.stage_targets_mm["camera"] == pytest.approx(
        least_vignetting.stage_targets_mm["camera"]
    )


def test_a_vendor_lens_file_joins_the_catalogue_and_the_session(panel, qtbot, tmp_path):
    qtbot.waitUntil(lambda: panel.catalog is not None, timeout=10000)
    bundled = len(panel.catalog.lenses)
    lens_file = Path(__file__).parents[1] / "design" / "fixtures" / "test-doublet.zmx"
    panel.add_lens_files([str(lens_file)])
    qtbot.waitUntil(lambda: "TEST-DOUBLET" in panel.catalog.lenses, timeout=10000)
    assert len(panel.catalog.lenses) == bundled + 1
    assert panel.catalog_parts.findText("TEST-DOUBLET") >= 0
    assert "Added 1 lenses from test-doublet.zmx: TEST-DOUBLET" in panel.banner.text
    panel.catalog_parts.setCurrentText("TEST-DOUBLET")
    panel.add_catalog_lens(panel.collimator_table)
    rows = panel.collimator_table.rowCount()
    assert panel.collimator_table.item(rows - 1, 0).text() == "TEST-DOUBLET"
    # the prescription's own focal length, traced through its surfaces
    assert float(panel.collimator_table.item(rows - 1, 1).text()) == pytest.approx(
        catalog_element("TEST-DOUBLET", panel.catalog).focal_mm, rel=1e-4
    )

    state = panel.session_state()
    assert state["lens_files"] == [str(lens_file)]
    other = LensPanel(Workbench())
    qtbot.addWidget(other)
    other.restore_session(state)
    assert other.collimator_table.item(rows - 1, 0).text() == "TEST-DOUBLET"
    other.shutdown()

    broken = tmp_path / "broken.zmx"
    broken.write_text("VERS 1\nSURF 0\n  DISZ 1\n")
    panel.add_lens_files([str(broken)])
    qtbot.waitUntil(lambda: "broken.zmx" in panel.banner.text, timeout=10000)
    assert "no surface is followed by glass" in panel.banner.text
    assert len(panel.catalog.lenses) == bundled + 1  # nothing added


def test_best_focus_shows_its_progress_and_cancels(panel, qtbot):
    panel.pupil = panel.drawn_pupil = gauss_pupil(2, 8)
    panel.select_design_file("retina-final")
    qtbot.waitUntil(
        lambda: "RMS radius by screen height" in panel.spots_label.text(), timeout=30000
    )
    messages, outcomes = [], []
    panel.tasks.progress.connect(lambda _name, _fraction, message: messages.append(message))
    panel.tasks.finished.connect(lambda name, outcome: outcomes.append((name, outcome)))
    panel.camera_placement.setCurrentText("best focus")
    qtbot.waitUntil(lambda: any("placements traced" in m for m in messages), timeout=30000)
    assert any(m.startswith("fitting the camera: ") for m in messages)
    panel.tasks.cancel_all()
    qtbot.waitUntil(lambda: ("ray trace", "cancelled") in outcomes, timeout=10000)
    assert panel.report.camera_shift_mm == 0.0  # nothing of the cancelled fit applied


def test_a_design_file_from_anywhere_fills_the_lists(panel, tmp_path):
    design = load_design(DESIGN_DIR / "first-design.toml")
    path = tmp_path / "mine.toml"
    save_design(replace(design, name="mine"), path)
    panel.open_design_file(path)
    assert panel.relay_table.item(0, 0).text() == design.relay.parts[0]
    assert panel.collimator_table.item(0, 0).text() == design.collimator.parts[0]
    assert panel.kept_design.name == "mine"
    assert panel.design_file.currentText() == "—"  # not one of the bundled design files
    path.write_text("format_version = 1\n[relay]\nlenses = ['AC508-075-A']\n")
    panel.open_design_file(path)
    assert "mine.toml: 'collimator' is missing" in panel.banner.text
    assert panel.kept_design.name == "mine"  # the lists stay as they were


def test_a_camera_clipped_at_the_clear_apertures_is_named(panel, qtbot, tmp_path):
    # first-design at its clear apertures loses 16 % of the edge field's pupil, 30 % in a
    # 36 mm lens tube on the collimator
    design = load_design(DESIGN_DIR / "first-design.toml")
    path = tmp_path / "tube.toml"
    save_design(
        replace(design, collimator=replace(design.collimator, mount_diameter_mm=36.0)), path
    )
    panel.open_design_file(path)
    qtbot.waitUntil(
        lambda: "RMS radius by screen height" in panel.spots_label.text(), timeout=30000
    )
    text = panel.spots_label.text()
    assert "rays are clipped at the lenses' clear apertures or mounts" in text
    lost = float(text.split("% of the pupil lost at 9.6 mm")[0].split()[-1])
    assert 20 < lost < 40 and "lost at 0 mm" not in text


def test_a_sim_bench_keeps_its_coverage_margin_and_a_smaller_one_shows_the_loss(qtbot, tmp_path):
    from exact_fill import uncentred_profile

    bench = load_bench(str(uncentred_profile(tmp_path)), seed=1)
    panel = LensPanel(Workbench(bench))
    qtbot.addWidget(panel)
    try:
        twin = bench.settings["paraxial_targets_mm"]
        assert panel.coverage_margin.value() == pytest.approx(2.30)  # shown rounded
        # the exact margin, so the lens panel's targets are the twin's (to the camera boxes'
        # rounding: the sensor's 5.2992 mm shows as 5.299)
        for role in ("relay", "collimator"):
            assert panel.report.stage_targets_mm[role] == pytest.approx(
                twin[role] - twin["screen"], abs=0.02
            )
        assert "100.0 % under the mounting tolerance budget" in panel.verdict.text()
        panel.coverage_margin.setValue(0.0)  # the paper's exact fill: centred, it loses 4.3 %
        assert panel.report.coverage_under_tolerances == pytest.approx(0.9566, abs=1e-4)
        assert "95.7 % under the mounting tolerance budget" in panel.verdict.text()
        assert "color:#b00" in panel.verdict.text()
        assert abs(panel.report.magnification) == pytest.approx(1.5971, abs=1e-4)
    finally:
        panel.shutdown()
        bench.close()
