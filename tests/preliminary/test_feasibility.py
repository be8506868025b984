"""Feasibility maps: paper design point, Figure feasRange's shrinking area, precedence and files."""

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import (
    CLASS_NAMES,
    DesignClass,
    FacilityLimits,
    Violations,
    evaluate_design,
    feasibility_map,
    fov_range_deg,
    load_feasibility_map,
)

HALF_INCH = FacilityLimits(collimator_radius_mm=12.7)


def per_cell_classes(f_r_axis, f_c_axis, fovs, limits):
    """Reference: every cell and every FoV evaluated one scalar at a time."""
    classes = np.zeros((len(f_r_axis), len(f_c_axis)), dtype=int)
    for i, f_r in enumerate(f_r_axis):
        for j, f_c in enumerate(f_c_axis):
            broken = set()
            for fov in fovs:
                broken.update(evaluate_design(f_r, f_c, fov, limits).violations.names())
            codes = [CLASS_NAMES.index(name) for name in broken]
            classes[i, j] = min(codes) if codes else 0
    return classes


def test_default_fov_range_is_4_to_22_by_quarter_degrees():
    fovs = fov_range_deg()
    assert fovs.size == 73
    assert fovs[0] == 4.0 and fovs[-1] == 22.0
    assert np.allclose(np.diff(fovs), 0.25)
    assert fov_range_deg(4.0, 5.1, 0.5).tolist() == [4.0, 4.5, 5.0, 5.1]


def test_paper_design_is_feasible_at_the_defaults():
    assert feasibility_map([82.8], [86.8]).classes[0, 0] == DesignClass.FEASIBLE
    grid = feasibility_map(np.linspace(20, 200, 91), np.linspace(20, 200, 91))
    assert grid.class_at(82.8, 86.8) == DesignClass.FEASIBLE


def test_half_inch_collimator_shrinks_the_feasible_area():
    axis = np.linspace(20, 200, 91)
    one_inch = feasibility_map(axis, axis).counts()
    half_inch = feasibility_map(axis, axis, limits=HALF_INCH).counts()
    assert 0 < half_inch["feasible"] < one_inch["feasible"] / 3
    assert half_inch["vignetting"] > one_inch["vignetting"]
    # only vignetting depends on the collimator radius
    for name in ("gap_screen_relay", "gap_relay_collimator", "length"):
        assert half_inch[name] == one_inch[name]
    assert feasibility_map([82.8], [86.8], limits=HALF_INCH).classes[0, 0] == DesignClass.VIGNETTING


def test_hand_checked_classes():
    # f_r = f_c = 50, FoV 22: M = -2 (50/11.75) tan(11 deg) = -1.654, s_sr = 50 (1 + 1/1.654) = 80.2
    assert evaluate_design(50.0, 50.0, 22.0).layout.screen_to_relay_mm == pytest.approx(
        80.2, abs=0.1
    )
    assert feasibility_map([50.0], [50.0]).classes[0, 0] == DesignClass.GAP_SCREEN_RELAY
    # f_r = 200, f_c = 86.8, FoV 4: M = -0.5159, s_sr = 587.6, s_ri = 303.2, total 977.6 > 850
    design = evaluate_design(200.0, 86.8, 4.0)
    assert design.layout.screen_to_collimator_mm == pytest.approx(977.6, abs=0.1)
    assert design.violations.names()[0] == "length"
    assert feasibility_map([200.0], [86.8]).classes[0, 0] == DesignClass.LENGTH


def test_precedence_of_classes():
    true, false = np.array(True), np.array(False)
    assert Violations(true, true, true, true).classes() == DesignClass.GAP_SCREEN_RELAY
    assert Violations(false, true, true, true).classes() == DesignClass.GAP_RELAY_COLLIMATOR
    assert Violations(false, false, true, true).classes() == DesignClass.LENGTH
    assert Violations(false, false, false, true).classes() == DesignClass.VIGNETTING
    assert Violations(false, false, false, false).classes() == DesignClass.FEASIBLE


@pytest.mark.parametrize("limits", [FacilityLimits(), HALF_INCH], ids=["1in", "0.5in"])
def test_vectorised_map_equals_per_cell_evaluation(limits):
    f_r_axis, f_c_axis = np.linspace(20, 180, 9), np.linspace(20, 180, 9)
    fovs = fov_range_deg(4.0, 22.0, 2.0)
    expected = per_cell_classes(f_r_axis, f_c_axis, fovs, limits)
    grid = feasibility_map(f_r_axis, f_c_axis, fovs, limits, max_chunk_elements=100)
    assert np.array_equal(grid.classes, expected)
    assert len(set(expected.ravel())) >= 4  # the grid crosses most class borders


def test_map_round_trips_through_npz(tmp_path):
    grid = feasibility_map(np.linspace(40, 160, 13), np.linspace(40, 160, 11), limits=HALF_INCH)
    grid.save(tmp_path / "map.npz")
    loaded = load_feasibility_map(tmp_path / "map.npz")
    assert np.array_equal(loaded.classes, grid.classes)
    assert np.array_equal(loaded.relay_focal_mm, grid.relay_focal_mm)
    assert np.array_equal(loaded.fov_deg, grid.fov_deg)
    assert loaded.limits == HALF_INCH
    with np.load(tmp_path / "map.npz", allow_pickle=False) as data:
        assert data["classes"].shape == (13, 11)
        assert int(data["format_version"]) == 1


def test_bad_files_and_parameters_are_explained(tmp_path):
    np.savez(tmp_path / "old.npz", format_version=99, kind="feasibility_map")
    with pytest.raises(RetinaError, match="format_version 99"):
        load_feasibility_map(tmp_path / "old.npz")
    (tmp_path / "junk.npz").write_text("not an archive")
    with pytest.raises(RetinaError, match="junk.npz is not a feasibility map"):
        load_feasibility_map(tmp_path / "junk.npz")
    with pytest.raises(RetinaError, match="pupil_mm"):
        FacilityLimits(pupil_mm=0.0)
    with pytest.raises(RetinaError, match="fov_min <= fov_max"):
        fov_range_deg(22.0, 4.0)
    with pytest.raises(RetinaError, match="strictly increasing"):
        feasibility_map([60.0, 50.0], [50.0, 60.0])
    with pytest.raises(RetinaError, match="collimator focal length must be a finite positive"):
        feasibility_map([50.0, 60.0], [-50.0, 60.0])
    with pytest.raises(RetinaError, match="outside the map"):
        feasibility_map([50.0, 60.0], [50.0, 60.0]).class_at(82.8, 55.0)
