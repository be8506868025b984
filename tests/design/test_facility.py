"""The facility model against the paper's section 4.3 tables."""

import numpy as np
import pytest

from retina_gui.core.design.facility import (
    DESIGN_DIR,
    FacilityDesign,
    LensGroup,
    build_facility,
    design_to_toml,
    focus_facility,
    load_design,
    spot_png,
    spot_table,
)
from retina_gui.core.errors import RetinaError

IDEAL = FacilityDesign("ideal", LensGroup(("IDEAL:82.8",)), LensGroup(("IDEAL:86.8",)))


@pytest.mark.parametrize(("objective", "edge_deg"), [(25.0, 10.07), (50.0, 5.05)])
def test_ideal_facility_reproduces_the_table_geometry(objective, edge_deg):
    rows = spot_table(build_facility(IDEAL, objective, 2.8), rings=6)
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
            out[name, objective] = spot_table(model, rings=8)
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
        # paper: 5-18 um for its final design; the shipped search result stays under 30 um
        assert final < 30 and final < first / 5, (objective, first, final)


def test_searched_design_matches_the_papers_focal_lengths():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    assert len(design.relay.parts) == 3 and len(design.collimator.parts) == 2
    model = build_facility(design, 25.0, 2.8)
    assert 60 < model.relay_focal_mm < 110 and 60 < model.collimator_focal_mm < 110
    assert model.length_mm < 850  # the rail


def test_design_file_round_trip_and_errors(tmp_path):
    design = load_design(DESIGN_DIR / "first-design.toml")
    path = tmp_path / "copy.toml"
    path.write_text(design_to_toml(design))
    again = load_design(path)
    assert again.relay == design.relay and again.collimator == design.collimator
    path.write_text(design_to_toml(design).replace("format_version = 1", "format_version = 7"))
    with pytest.raises(RetinaError, match="format_version must be 1"):
        load_design(path)
    path.write_text("format_version = 1\n[relay]\nlenses = ['AC508-075-A']\n")
    with pytest.raises(RetinaError, match=r"missing \[collimator\]"):
        load_design(path)
    with pytest.raises(RetinaError, match="n - 1 gaps"):
        LensGroup(("AC508-075-A", "AC508-100-A"), ())


def test_spot_png(tmp_path):
    path = tmp_path / "spots.png"
    spot_png(
        build_facility(load_design(DESIGN_DIR / "first-design.toml"), 25.0, 2.8), path, rings=4
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
