"""The facility model against the paper's section 4.3 tables."""

from dataclasses import replace

import numpy as np
import pytest

from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    FacilityDesign,
    LensGroup,
    at_aperture,
    build_facility,
    camera_range_mm,
    design_to_toml,
    focus_facility,
    group_equivalent,
    load_design,
    save_design,
    spot_png,
    spot_table,
)
from retina_gui.core.design.search import is_feasible
from retina_gui.core.design.tracer import gauss_pupil, hexapolar
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import DEFAULT_LIMITS
from retina_gui.core.preliminary.paraxial import paraxial_layout
from retina_gui.core.preliminary.vignetting import cast_extremal_rays

IDEAL = FacilityDesign("ideal", LensGroup(("IDEAL:82.8",)), LensGroup(("IDEAL:86.8",)))


@pytest.mark.parametrize(("objective", "edge_deg"), [(25.0, 10.07), (50.0, 5.05)])
def test_ideal_facility_reproduces_the_table_geometry(objective, edge_deg):
    rows = spot_table(build_facility(IDEAL, objective, 2.8), pupil=gauss_pupil(2, 8))
    assert [r["screen_mm"] for r in rows] == [0.0, 3.2, 6.4, 9.6]
    # paper: 9.6 mm on the screen -> 4.41 mm on the detector for both objectives
    np.testing.assert_allclose([r["detector_mm"] for r in rows], [0, 1.47, 2.94, 4.41], atol=0.01)
    assert rows[-1]["field_deg"] == pytest.approx(edge_deg, abs=0.1)
    assert max(r["rms_um"] for r in rows) < 1e-6  # ideal lenses image perfectly


@pytest.fixture(scope="module")
def tables():
    out = {}
    for name in ("first-design", "retina-final"):
        design = load_design(DESIGN_DIR / f"{name}.toml")
        for objective in (25.0, 50.0):
            model = focus_facility(design, objective, 2.8)
            out[name, objective] = spot_table(model)
    return out


def test_first_design_spots_are_as_bad_as_the_papers(tables):
    # paper table 1: 47-128 um (25 mm objective), 219-299 um (50 mm objective)
    for objective in (25.0, 50.0):
        rms = [r["rms_um"] for r in tables["first-design", objective]]
        assert min(rms) > 40 and max(rms) < 600, rms
        assert rms[-1] == max(rms)  # the field edge is the worst


def test_searched_design_is_much_better_than_the_first(tables):
    for objective in (25.0, 50.0):
        first = max(r["rms_um"] for r in tables["first-design", objective])
        final = max(r["rms_um"] for r in tables["retina-final", objective])
        # paper: 5-18 um for its final design; with the camera at its least-vignetting distance
        # the shipped design measures 17.4 (25 mm) and 17.2 um (50 mm) at the field edge
        assert final < 19.2 and final < first / 5, (objective, first, final)


# pupil integrals (the default quadrature): the paper's final design gets 10.4, 7.7, 5.0, 17.3
# (25 mm) and 12.0, 11.8, 12.6, 17.6 um (50 mm)
FITTED_CAMERA_RMS_UM = {
    (25.0, "worst"): [11.0, 9.7, 8.0, 11.0],
    (50.0, "sum"): [10.6, 9.6, 8.5, 13.0],
}


@pytest.mark.parametrize(("objective", "criterion"), list(FITTED_CAMERA_RMS_UM))
def test_fitting_the_camera_distance_flattens_the_field(objective, criterion):
    # the lenses to their full diameters, as retina-final was searched (--clear-aperture full)
    design, catalog = load_design(DESIGN_DIR / "retina-final.toml"), load_catalog().full_apertures()
    # a coarser quadrature for the fit (it lands within 1 um of the camera the default's fit
    # finds, at half the time); the spots below are the default's
    fit_pupil = gauss_pupil(2, 12)
    model = focus_facility(
        design, objective, 2.8, catalog, pupil=fit_pupil, camera="best", criterion=criterion
    )
    low, high = camera_range_mm(design, objective, 2.8, catalog)
    assert low < model.camera_shift_mm < high and abs(model.camera_shift_mm) > 5
    rows = spot_table(model)
    assert max(r["vignetted_fraction"] for r in rows) == 0.0
    np.testing.assert_allclose(
        [r["rms_um"] for r in rows], FITTED_CAMERA_RMS_UM[objective, criterion], atol=0.6
    )
    # every field inside the paper's worst final-design spot (17.6 um at the 50 mm field edge)
    assert max(r["rms_um"] for r in rows) < 14.0


def test_camera_range_is_the_vignetting_limit():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    catalog = load_catalog()
    for objective in (25.0, 50.0):
        low, high = camera_range_mm(design, objective, 2.8, catalog)
        model = build_facility(design, objective, 2.8, catalog)
        relay = group_equivalent(design.relay, catalog)
        collimator = group_equivalent(design.collimator, catalog)
        s_ri = paraxial_layout(relay.focal_mm, collimator.focal_mm, model.fov_deg)
        s_cam = model.camera_z_mm - model.collimator_z_mm - float(collimator.length_mm)
        s_cam -= float(collimator.back_principal_mm)
        usage = cast_extremal_rays(
            model.fov_deg,
            objective / 2.8,
            collimator.focal_mm,
            22.86,  # the 2-inch achromats' clear radius, 90 % of 25.4 mm
            s_ri.relay_to_image_mm,
            22.86,
            np.array([s_cam + low, s_cam, s_cam + high, s_cam + high + 1]),
        ).lens_usage_pct
        assert low < 0 < high
        assert usage[1] < 100 and usage[3] > 100  # inside the range, and past its far end
        assert usage[2] == pytest.approx(100, abs=1e-6)
    with pytest.raises(RetinaError, match="camera placement"):
        focus_facility(design, 25.0, 2.8, camera="moved")


def test_the_clear_aperture_design_is_feasible_over_the_fov_it_was_searched_for():
    design = load_design(DESIGN_DIR / "retina-clear.toml")
    catalog = load_catalog()
    assert design.notes["fov_deg"] == [4.0, 18.0] and design.notes["clear_aperture"] == "clear"
    assert is_feasible(design.relay, design.collimator, catalog, DEFAULT_LIMITS, (4.0, 18.0))
    assert not is_feasible(design.relay, design.collimator, catalog, DEFAULT_LIMITS)


def test_searched_design_is_feasible_with_the_papers_lens_counts():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    catalog = load_catalog()
    assert len(design.relay.parts) == 3 and len(design.collimator.parts) == 2  # as the paper's
    assert is_feasible(design.relay, design.collimator, catalog.full_apertures(), DEFAULT_LIMITS)
    # at the clear apertures its extremal rays leave the lenses above 18.8 deg FoV
    assert not is_feasible(design.relay, design.collimator, catalog, DEFAULT_LIMITS)
    assert is_feasible(design.relay, design.collimator, catalog, DEFAULT_LIMITS, (4.0, 18.5))
    for objective in (25.0, 50.0):
        model = build_facility(design, objective, 2.8, catalog)
        # longer focal lengths than the paper's 82.8/86.8 mm, as section 4.3 prefers
        assert model.relay_focal_mm > 82.8 and model.collimator_focal_mm > 86.8
        assert model.length_mm < 850  # the rail


def test_design_file_round_trip_and_errors(tmp_path):
    design = load_design(DESIGN_DIR / "first-design.toml")
    path = tmp_path / "copy.toml"
    path.write_text(design_to_toml(design))
    again = load_design(path)
    assert again.relay == design.relay and again.collimator == design.collimator
    path.write_text(design_to_toml(design).replace("format_version = 1", "format_version = 7"))
    with pytest.raises(RetinaError, match="format_version is 7, this workbench reads 1"):
        load_design(path)
    path.write_text("format_version = 1\n[relay]\nlenses = ['AC508-075-A']\n")
    with pytest.raises(RetinaError, match=r"copy.toml: 'collimator' is missing"):
        load_design(path)
    with pytest.raises(RetinaError, match="n - 1 gaps"):
        LensGroup(("AC508-075-A", "AC508-100-A"), ())


def test_spot_png(tmp_path):
    path = tmp_path / "spots.png"
    spot_png(
        build_facility(load_design(DESIGN_DIR / "first-design.toml"), 25.0, 2.8),
        path,
        drawn=hexapolar(4),
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_focus_facility_reports_every_trace_and_stops_when_asked():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    counts = []

    class Stop(Exception):
        pass

    def on_trace(count: int) -> None:
        counts.append(count)
        if count == 5:
            raise Stop

    with pytest.raises(Stop):
        focus_facility(design, 25.0, 2.8, pupil=gauss_pupil(2, 8), camera="best", on_trace=on_trace)
    assert counts == [1, 2, 3, 4, 5]


def test_a_smaller_screen_moves_the_stages_and_the_design_file_keeps_it(tmp_path):
    design = load_design(DESIGN_DIR / "retina-final.toml")
    assert design.screen_height_mm == pytest.approx(11.75)  # the paper's OLED
    bench_screen = replace(design, screen_height_mm=11.52)  # the simulated bench's
    paper, smaller = build_facility(design, 25.0, 2.8), build_facility(bench_screen, 25.0, 2.8)
    # the same FoV from a smaller screen needs a larger magnification |M| = 2 f_c tan / h_s
    assert smaller.magnification == pytest.approx(paper.magnification * 11.75 / 11.52, rel=1e-9)
    assert smaller.collimator_z_mm > paper.collimator_z_mm
    path = tmp_path / "bench.toml"
    save_design(bench_screen, path)
    assert load_design(path).screen_height_mm == pytest.approx(11.52)
    path.write_text(path.read_text().replace("screen_height_mm = 11.52", 'screen_height_mm = "x"'))
    with pytest.raises(RetinaError, match="'screen_height_mm': must be float, got str 'x'"):
        load_design(path)


def test_clear_apertures_and_mounts_vignette_the_edge_field(tmp_path):
    design = load_design(DESIGN_DIR / "first-design.toml")
    tube = replace(design, collimator=replace(design.collimator, mount_diameter_mm=36.0))
    save_design(tube, tmp_path / "tube.toml")
    assert load_design(tmp_path / "tube.toml").collimator.mount_diameter_mm == 36.0
    catalog = load_catalog()
    lost = {}
    for name, placed in (
        ("clear", design),
        ("tube", tube),
        ("full", at_aperture(tube, catalog, "full")[0]),
    ):
        used = catalog.full_apertures() if name == "full" else catalog
        rows = spot_table(build_facility(placed, 25.0, 2.8, used))
        lost[name] = [row["vignetted_fraction"] for row in rows]
    np.testing.assert_allclose(lost["clear"], [0, 0, 0, 0.1623], atol=1e-3)
    np.testing.assert_allclose(lost["tube"], [0, 0, 0, 0.2965], atol=1e-3)
    np.testing.assert_allclose(lost["full"], [0, 0, 0, 0.0599], atol=1e-3)  # to the lens edges
    with pytest.raises(RetinaError, match="mount's inner diameter"):
        replace(design.relay, mount_diameter_mm=0.0)
