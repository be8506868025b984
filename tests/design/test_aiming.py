"""Ray aiming by fitted Newton steps: rays meet the stop within the aiming tolerance, and the spot
figures agree with the previous implementation's (finite-difference aiming at ddc5eec, the
fixture), to 1e-9 mm in ray positions and 1e-6 um in RMS radii."""

import json
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.design.analysis import (
    FRAUNHOFER_NM,
    ObjectSpec,
    chief_ray_heights,
    field_curvature,
    paraxial_image_z,
    spot_diagram,
    trace_bundle,
)
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    TABLE_SCREEN_MM,
    LensGroup,
    build_facility,
    camera_range_mm,
    facility_spots,
    load_design,
)
from retina_gui.core.design.search import SearchSpace, spot_costs, with_clear_gaps
from retina_gui.core.design.tracer import collimated_stack, gauss_pupil, hexapolar

PREVIOUS = json.loads((Path(__file__).parent / "fixtures" / "previous_spots.json").read_text())
AIM_TOLERANCE_MM = 1e-9  # at the stop, as before
POSITION_MM, RMS_UM = 1e-9, 1e-6


@pytest.fixture(scope="module")
def cases():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    catalog, full = load_catalog(), load_catalog().full_apertures()
    ac254 = collimated_stack([catalog.get("AC254-100-A")], [], 12.0)
    wide = collimated_stack([catalog.get("AC254-100-A")], [], 30.0)
    found = {
        f"retina-final {f:g} mm": facility_spots(build_facility(design, f, 2.8)) for f in (25, 50)
    }
    found["retina-final 25 mm, hexapolar 18"] = facility_spots(
        build_facility(design, 25.0, 2.8), TABLE_SCREEN_MM, hexapolar(18)
    )
    for objective, beyond in ((25.0, 5.0), (50.0, 15.0)):
        limit = camera_range_mm(design, objective, 2.8, full)[1]
        model = build_facility(design, objective, 2.8, full, 0.0, limit + beyond)
        name = f"retina-final {objective:g} mm, full apertures, camera {beyond:g} mm past its limit"
        found[name] = facility_spots(model)
    found["AC254-100-A EPD 12, best focus"] = spot_diagram(
        ac254, ObjectSpec((0.0, 2.0, 4.0)), None, focus="best"
    )
    found["AC254-100-A EPD 30 (vignetted)"] = spot_diagram(
        wide, ObjectSpec((0.0, 3.0)), paraxial_image_z(ac254)
    )
    return found


@pytest.mark.parametrize("name", list(PREVIOUS["spots"]))
def test_spots_agree_with_the_previous_implementation(cases, name):
    spots, before = cases[name], PREVIOUS["spots"][name]
    every = before["every"]
    np.testing.assert_allclose(
        spots.xy_mm[:, :, ::every], before["xy_mm"], rtol=0, atol=POSITION_MM
    )
    np.testing.assert_allclose(
        spots.pupil_weights[:, :, ::every], before["pupil_weights"], rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(spots.rms_um(), before["rms_um"], rtol=0, atol=RMS_UM)
    np.testing.assert_allclose(
        spots.polychromatic_rms_um(), before["polychromatic_rms_um"], rtol=0, atol=RMS_UM
    )
    np.testing.assert_allclose(spots.centroid_mm(), before["centroid_mm"], rtol=0, atol=POSITION_MM)
    np.testing.assert_allclose(
        spots.vignetted_fraction(), before["vignetted_fraction"], rtol=0, atol=1e-9
    )
    assert spots.image_z_mm == pytest.approx(before["image_z_mm"], abs=POSITION_MM)


def test_chief_rays_field_curvature_and_screening_costs_agree_with_the_previous_implementation():
    before = PREVIOUS["chief_and_field"]
    model = build_facility(load_design(DESIGN_DIR / "retina-final.toml"), 25.0, 2.8)
    obj = ObjectSpec(TABLE_SCREEN_MM, 0.0)
    np.testing.assert_allclose(
        chief_ray_heights(model.system, obj, model.detector_z_mm),
        before["retina-final 25 mm chief ray heights"],
        rtol=0,
        atol=POSITION_MM,
    )
    np.testing.assert_allclose(
        field_curvature(model.system, obj, model.detector_z_mm),
        before["retina-final 25 mm field curvature"],
        rtol=0,
        atol=1e-6,
    )
    catalog = load_catalog()
    ac254 = collimated_stack([catalog.get("AC254-100-A")], [], 12.0)
    np.testing.assert_allclose(
        field_curvature(ac254, ObjectSpec((0.0, 2.0, 4.0)), paraxial_image_z(ac254)),
        before["AC254-100-A field curvature"],
        rtol=0,
        atol=1e-6,
    )
    screening = PREVIOUS["screening_costs_um"]
    space = SearchSpace(tuple(screening["parts"]))
    for relay, costs in screening["costs"].items():
        parts = tuple(relay.split(" + "))
        group = with_clear_gaps(LensGroup(parts, (0.0,) * (len(parts) - 1)), 2.0, catalog)
        found = spot_costs(group, LensGroup((screening["collimator"],)), catalog, space)
        np.testing.assert_allclose(found, costs, rtol=0, atol=RMS_UM)


def _stop_miss_mm(system, obj, pupil, wavelengths=FRAUNHOFER_NM):
    hits: list = []
    rays, shape = trace_bundle(system, obj, pupil, wavelengths, clip=False, hits=hits)
    x, y = hits[system.stop]
    target = np.broadcast_to(pupil, (*shape, 2)).reshape(-1, 2)
    radius = system.surfaces[system.stop].semi_diameter_mm
    return np.max(np.hypot(x - radius * target[:, 0], y - radius * target[:, 1])), rays


@pytest.mark.parametrize(
    "design, objective",
    [("retina-final", 25.0), ("retina-final", 50.0), ("first-design", 25.0)],
)
def test_aimed_rays_meet_the_stop_within_the_tolerance(design, objective):
    # first-design's pupil is too aberrated for the fitted steps from the paraxial start: its
    # rays go on by finite-difference Newton steps
    model = build_facility(load_design(DESIGN_DIR / f"{design}.toml"), objective, 2.8)
    obj = ObjectSpec(TABLE_SCREEN_MM, 0.0)
    # the quadrature (traced on its mirror half), hexapolar rings (points on x = 0 mirror
    # themselves) and a pattern with no mirror in it
    lopsided = gauss_pupil().points * 0.9 + [0.07, -0.02]
    for pupil in (gauss_pupil().points, hexapolar(6).points, lopsided, np.zeros((1, 2))):
        miss, rays = _stop_miss_mm(model.system, obj, pupil)
        assert miss < AIM_TOLERANCE_MM
        assert np.isfinite(rays.position).all()


def test_an_object_at_infinity_is_aimed_at_a_stop_inside_the_lens():
    catalog = load_catalog()
    system = collimated_stack([catalog.get("AC254-100-A"), catalog.get("LA1131-A")], [5.0], 12.0)
    inside = type(system)(system.surfaces, stop=2)  # the achromat's last face as the stop
    miss, rays = _stop_miss_mm(inside, ObjectSpec((0.0, 3.0, 6.0)), hexapolar(5).points)
    assert miss < AIM_TOLERANCE_MM and rays.valid.all()


def test_the_mirrored_half_traces_as_the_whole_pupil():
    model = build_facility(load_design(DESIGN_DIR / "retina-final.toml"), 50.0, 2.8)
    obj = ObjectSpec(TABLE_SCREEN_MM, 0.0)
    points = gauss_pupil().points
    half, _ = trace_bundle(model.system, obj, points)
    # the same points given per field and wavelength are traced whole, without the mirror
    whole, shape = trace_bundle(model.system, obj, np.broadcast_to(points, (4, 3, *points.shape)))
    # both aimed to the tolerance, so alike within it (magnified to the detector)
    np.testing.assert_allclose(half.position, whole.position, rtol=0, atol=POSITION_MM)
    np.testing.assert_allclose(half.direction, whole.direction, rtol=0, atol=1e-10)
    assert np.array_equal(half.valid, whole.valid)
    x = half.position[:, 0].reshape(shape)
    mirror = np.argmin(
        np.abs(points[:, None, 0] + points[None, :, 0])
        + np.abs(points[:, None, 1] - points[None, :, 1]),
        axis=1,
    )
    np.testing.assert_allclose(x, -x[..., mirror], rtol=0, atol=1e-12)  # x mirrored exactly
