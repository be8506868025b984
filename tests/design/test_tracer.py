"""The ray tracer against optiland, an ideal lens, and textbook spherical aberration."""

import json
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.design.analysis import (
    ObjectSpec,
    back_focal_mm,
    best_focus_z,
    distortion_pct,
    effective_focal_mm,
    field_curvature,
    paraxial_image_z,
    spot_diagram,
    trace_bundle,
)
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.tracer import (
    OpticalSystem,
    Surface,
    collimated_stack,
    gauss_pupil,
    hexapolar,
    launch,
    trace,
)
from retina_gui.core.errors import RetinaError

D_LINE = (587.6,)
REFERENCE = json.loads((Path(__file__).parent / "fixtures" / "optiland_reference.json").read_text())


@pytest.mark.parametrize("case", REFERENCE["cases"], ids=lambda c: c["name"])
def test_matches_optiland(case):
    catalog = load_catalog()
    system = collimated_stack([catalog.get(p) for p in case["lenses"]], case["gaps"], case["epd"])
    assert effective_focal_mm(system) == pytest.approx(case["efl_mm"], rel=1e-9)
    assert back_focal_mm(system) == pytest.approx(case["bfl_mm"], rel=1e-9)
    # optiland's figure weighs the hexapolar rays alike: the same statistic of the same rays
    wavelengths = REFERENCE["wavelengths_nm"]
    pupil = hexapolar(REFERENCE["rings"]).points
    rays, shape = trace_bundle(system, ObjectSpec(tuple(case["fields"])), pupil, wavelengths)
    assert rays.valid.all()
    xy = rays.at_z(paraxial_image_z(system)).reshape(*shape, 2)
    spread = xy - xy.mean(axis=2, keepdims=True)
    rms_um = 1000 * np.sqrt(np.mean(np.sum(spread**2, axis=-1), axis=2))
    np.testing.assert_allclose(rms_um, case["rms_um"], atol=0.05)


def test_hexapolar_sampling():
    pupil = hexapolar(6)
    assert pupil.points.shape == (1 + 3 * 6 * 7, 2)
    assert np.max(np.hypot(*pupil.points.T)) == pytest.approx(1.0)
    assert np.allclose(pupil.points.mean(axis=0), 0.0)
    # area weights: the centre stands for the disc of radius 1/12, the rim ring for 5.5/6-1
    assert pupil.weights.sum() == pytest.approx(1.0)
    assert pupil.weights[0] == pytest.approx((0.5 / 6) ** 2)
    assert pupil.weights[-36:].sum() == pytest.approx(1 - (5.5 / 6) ** 2)


def test_ideal_lens_focuses_perfectly():
    stop = Surface(0.0, semi_diameter_mm=10.0)
    lens = Surface(5.0, semi_diameter_mm=20.0, focal_mm=50.0)
    system = OpticalSystem((stop, lens), stop=0)
    spots = spot_diagram(system, ObjectSpec((0.0, 3.0, 8.0)), 55.0)
    assert np.max(spots.rms_um()) < 1e-9
    # an ideal lens images a field angle theta to f tan(theta)
    np.testing.assert_allclose(
        spots.centroid_mm()[:, 1], 50 * np.tan(np.radians([0.0, 3.0, 8.0])), atol=1e-9
    )
    assert np.allclose(distortion_pct(system, ObjectSpec((3.0, 8.0)), 55.0), 0.0, atol=1e-9)


def test_plano_convex_orientation_spherical_aberration():
    # curved side towards the collimated beam minimises spherical aberration (textbook)
    catalog = load_catalog()
    rms = {}
    for orientation in ("", ":R"):
        system = collimated_stack([catalog.get("LA1131-A" + orientation)], [], 12.0)
        spots = spot_diagram(system, ObjectSpec((0.0,)), None, D_LINE, focus="best")
        rms[orientation] = spots.rms_um()[0, 0]
    assert rms[""] < 0.5 * rms[":R"]
    # third-order spherical aberration: the blur radius grows as the aperture cubed
    small = collimated_stack([catalog.get("LA1131-A")], [], 6.0)
    small_rms = spot_diagram(small, ObjectSpec((0.0,)), None, D_LINE, focus="best")
    assert rms[""] / small_rms.rms_um()[0, 0] == pytest.approx(8.0, rel=0.1)


def test_best_focus_beats_paraxial_focus():
    catalog = load_catalog()
    system = collimated_stack([catalog.get("LA1131-A")], [], 12.0)
    obj = ObjectSpec((0.0, 2.0))
    paraxial = spot_diagram(system, obj, paraxial_image_z(system))
    best = spot_diagram(system, obj, None, focus="best")
    assert best.image_z_mm < paraxial.image_z_mm  # marginal rays focus short (under-corrected)
    assert np.sum(best.polychromatic_rms_um() ** 2) < np.sum(paraxial.polychromatic_rms_um() ** 2)
    pupil = gauss_pupil()
    rays, shape = trace_bundle(system, obj, pupil.points)
    assert best_focus_z(rays, shape, pupil.weights) == pytest.approx(best.image_z_mm)
    assert best_focus_z(rays, shape) != pytest.approx(best.image_z_mm, abs=1e-3)  # rays alike


def test_field_curvature_of_a_singlet_is_inward_and_tangential_stronger():
    catalog = load_catalog()
    system = collimated_stack([catalog.get("AC254-100-A")], [], 10.0)
    tangential, sagittal = field_curvature(
        system, ObjectSpec((0.0, 2.0, 4.0)), paraxial_image_z(system)
    )
    assert abs(tangential[0]) < 1e-3 and abs(sagittal[0]) < 1e-3
    assert tangential[2] < sagittal[2] < 0  # curves towards the lens, T about 3x S
    # Petzval/astigmatism: both grow with the square of the field angle
    assert tangential[2] / tangential[1] == pytest.approx(4.0, rel=0.1)


def test_clear_aperture_vignettes_by_area():
    catalog = load_catalog()
    lens = catalog.get("AC254-100-A")  # 25.4 mm across, clear aperture 90 % of that
    assert lens.clear_semi_diameters_mm() == pytest.approx((11.43,) * 3)
    system = collimated_stack([lens], [], 30.0)  # a beam wider than the lens
    obj, z = ObjectSpec((0.0,)), paraxial_image_z(system)
    lost = 1 - (11.43 / 15) ** 2  # the share of the 15 mm beam outside the 11.43 mm clear radius
    drawn = spot_diagram(system, obj, z, pupil=hexapolar(10))
    # rings at radius 1.5 i mm are kept up to the 11.43 mm clear radius: rings 0-7 of 0-10, whose
    # annuli reach 7.5 / 10 of the pupil radius
    assert drawn.vignetted_fraction()[0] == pytest.approx(1 - 0.75**2)
    integrated = spot_diagram(system, obj, z)  # the quadrature laid over the kept disc
    assert integrated.vignetted_fraction()[0] == pytest.approx(lost, rel=1e-4)
    assert integrated.valid.all()
    kept = collimated_stack([lens], [], 2 * 11.43)
    np.testing.assert_allclose(integrated.rms_um(), spot_diagram(kept, obj, z).rms_um(), rtol=1e-3)
    # to the mechanical edge, as before clear apertures: 12.7 mm kept, rings 0-8
    full = collimated_stack([lens.full_aperture()], [], 30.0)
    assert spot_diagram(full, obj, z).vignetted_fraction()[0] == pytest.approx(
        1 - (12.7 / 15) ** 2, rel=1e-4
    )
    assert spot_diagram(full, obj, z, pupil=hexapolar(10)).vignetted_fraction()[0] == (
        pytest.approx(1 - 0.85**2)
    )


def test_total_internal_reflection_flags_rays():
    system = OpticalSystem(
        (Surface(0.0, 0.0, 50.0, "N-SF11"), Surface(5.0, -0.2, 50.0, "")), stop=0
    )
    rays = launch([[0, 4.9, -1.0]], [[0, 0, 1.0]], [0])
    assert not trace(system, rays, [587.6]).valid[0]


def test_stack_needs_matching_gaps():
    lens = load_catalog().get("AC254-100-A")
    with pytest.raises(RetinaError, match="2 lenses need 1 air gaps"):
        collimated_stack([lens, lens], [], 10.0)
