"""RMS spots as pupil integrals: the quadrature against converged references, vignetted or not."""

from dataclasses import replace

import numpy as np
import pytest

from retina_gui.core.design.analysis import (
    FRAUNHOFER_NM,
    ObjectSpec,
    paraxial_image_z,
    spot_diagram,
)
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    DESIGN_DIR,
    build_facility,
    camera_range_mm,
    facility_spots,
    load_design,
)
from retina_gui.core.design.tracer import collimated_stack, gauss_pupil
from retina_gui.core.errors import RetinaError

DENSE = gauss_pupil(16, 96)  # exact to rho^62, 96 azimuths: a converged reference


def test_the_quadrature_integrates_the_pupil_exactly():
    pupil = gauss_pupil()
    rho2 = np.sum(pupil.points**2, axis=1)
    theta = np.arctan2(pupil.points[:, 1], pupil.points[:, 0])
    assert pupil.weights.sum() == pytest.approx(1.0)
    for n in range(8):  # the area mean of rho^2n over the unit disc is 1 / (n + 1)
        assert np.sum(pupil.weights * rho2**n) == pytest.approx(1 / (n + 1), rel=1e-12)
    for k in range(1, 32):
        assert np.sum(pupil.weights * rho2 * np.cos(k * theta)) == pytest.approx(0.0, abs=1e-12)
    assert np.sum(pupil.weights * rho2**8) != pytest.approx(1 / 9, rel=1e-6)  # 4 rings only
    with pytest.raises(RetinaError, match="rings and arms"):
        gauss_pupil(0)


def test_ac508_075_per_wavelength_rms_matches_the_continuous_pupil():
    # EPD 10 mm, paraxial d-line focus, object at infinity, the lens as sold (R1 = 50.8 mm
    # towards the object), stop at its first vertex: the continuous-pupil values
    system = collimated_stack([load_catalog().get("AC508-075-A")], [], 10.0)
    spots = spot_diagram(system, ObjectSpec((0.0, 2.0, 4.0)), paraxial_image_z(system))
    expected = [[10.89, 3.70, 2.14], [16.17, 8.93, 4.10], [32.57, 25.32, 20.34]]
    np.testing.assert_allclose(spots.rms_um(), expected, rtol=0.02)
    assert not spots.vignetted_fraction().any()


def _lens_case(parts, epd, fields):
    system = collimated_stack([load_catalog().get(p) for p in parts], [], epd)
    obj, z = ObjectSpec(fields), paraxial_image_z(system)
    return lambda pupil: spot_diagram(system, obj, z, pupil=pupil)


def _facility_case(objective, beyond_mm):
    """retina-final at 9.6 mm on the screen, lenses to their full diameters, the camera
    `beyond_mm` past its vignetting limit (None: at its least-vignetting distance)."""
    catalog = load_catalog().full_apertures()
    design = load_design(DESIGN_DIR / "retina-final.toml")
    limit = camera_range_mm(design, objective, 2.8, catalog)[1]
    shift = 0.0 if beyond_mm is None else limit + beyond_mm
    model = build_facility(design, objective, 2.8, catalog, 0.0, shift)
    return lambda pupil: facility_spots(model, (9.6,), pupil)


CASES = {
    "singlet": (lambda: _lens_case(["LA1131-A"], 10.0, (0.0, 5.0)), 0.0),
    "achromat off axis": (lambda: _lens_case(["AC254-100-A"], 12.0, (4.0,)), 0.0),
    "retina-final 25 mm": (lambda: _facility_case(25.0, None), 0.0),
    "retina-final 25 mm, vignetted": (lambda: _facility_case(25.0, 5.0), 0.42),
    "retina-final 50 mm, vignetted": (lambda: _facility_case(50.0, 15.0), 0.15),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_default_integration_is_within_half_a_percent_of_a_dense_one(name):
    make, lost = CASES[name]
    spots = make()
    default, dense = spots(None), spots(DENSE)
    assert len(gauss_pupil().weights) < 469  # fewer rays than 12 hexapolar rings
    np.testing.assert_allclose(
        default.polychromatic_rms_um(), dense.polychromatic_rms_um(), rtol=0.005
    )
    np.testing.assert_allclose(default.rms_um(), dense.rms_um(), rtol=0.005)
    np.testing.assert_allclose(default.vignetted_fraction()[-1], lost, atol=0.01)
    np.testing.assert_allclose(default.vignetted_fraction(), dense.vignetted_fraction(), atol=2e-3)


def test_a_vignetted_pupil_integral_agrees_with_rays_weighted_by_what_they_transmit():
    # independent of the region fit: a dense quadrature over the whole pupil whose lost rays
    # weigh 0 (it converges slowly, as the pupil's edge crosses its rings)
    spots = _facility_case(25.0, 5.0)
    blind = replace(gauss_pupil(32, 128), rings=0, arms=0)
    default, weighed = spots(None), spots(blind)
    assert weighed.vignetted_fraction()[0] == pytest.approx(
        default.vignetted_fraction()[0], abs=2e-3
    )
    np.testing.assert_allclose(
        default.polychromatic_rms_um(), weighed.polychromatic_rms_um(), rtol=0.005
    )


def test_polychromatic_rms_weighs_the_wavelengths():
    spots = _lens_case(["AC254-100-A"], 12.0, (0.0, 4.0))
    equal = spots(None)
    system = collimated_stack([load_catalog().get("AC254-100-A")], [], 12.0)
    obj, z = ObjectSpec((0.0, 4.0)), paraxial_image_z(system)
    d_only = spot_diagram(system, obj, z, weights=(0, 2, 0))
    np.testing.assert_allclose(d_only.polychromatic_rms_um(), equal.rms_um()[:, 1], rtol=1e-9)
    red = spot_diagram(system, obj, z, weights=(1, 1, 4))
    assert np.all(np.abs(red.polychromatic_rms_um() - equal.polychromatic_rms_um()) > 0.01)
    assert "656.3 nm 0.667" in red.rms_definition()
    assert "4 rings x 32 arms" in equal.rms_definition()
    with pytest.raises(RetinaError, match="one finite weight"):
        spot_diagram(system, obj, z, FRAUNHOFER_NM, weights=(1, 1))
