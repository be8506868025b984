"""Facility configurations: equivalent lenses, stage targets, extremal rays (sections 4.1-4.3)."""

from dataclasses import replace

import numpy as np
import pytest

from retina_gui.core.design.configuration import (
    CameraSpec,
    FacilityConfig,
    LensElement,
    LensSystem,
    catalog_element,
    config_from_design,
    evaluate,
    extremal_rays_mm,
    with_camera_shift,
)
from retina_gui.core.design.facility import DESIGN_DIR, build_facility, load_design
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import FacilityLimits
from retina_gui.core.preliminary.lens_systems import (
    compose,
    equivalent_lens,
    free_space,
    thick_lens,
    thin_lens,
    two_lens_focal_mm,
)
from retina_gui.core.preliminary.paraxial import SCREEN_HEIGHT_MM
from retina_gui.core.preliminary.vignetting import cast_extremal_rays

CAMERA = CameraSpec("cam-25mm", 25.0, 1536 * 0.00345, 0.00345, 2.8)
PAPER = FacilityConfig(LensSystem.single(82.8, 25.4), LensSystem.single(86.8, 25.4), CAMERA)


def test_paper_design_targets_follow_the_paraxial_model():
    report = evaluate(PAPER)
    fov = np.radians(CAMERA.fov_deg)
    m = -2 * 86.8 / SCREEN_HEIGHT_MM * np.tan(fov / 2)
    assert report.magnification == pytest.approx(m)
    s_sr, s_ri = 82.8 * (1 - 1 / m), 82.8 * (1 - m)
    assert report.stage_targets_mm["relay"] == pytest.approx(s_sr)
    assert report.stage_targets_mm["collimator"] == pytest.approx(s_sr + s_ri + 86.8)
    assert report.stage_targets_mm["camera"] == pytest.approx(
        s_sr + s_ri + 86.8 + report.camera_distance_mm
    )
    assert report.violations == [] and not report.vignetted
    assert 0 < report.lens_usage_pct < 100


def test_multi_lens_systems_use_their_principal_planes():
    relay = LensSystem((LensElement(150, 25.4), LensElement(180, 25.4)), (6.0,))
    collimator = LensSystem((LensElement(160, 25.4), LensElement(190, 12.7)), (4.0,))
    report = evaluate(FacilityConfig(relay, collimator, CAMERA))
    assert float(report.relay.focal_mm) == pytest.approx(two_lens_focal_mm(150, 180, 6.0))
    assert float(report.collimator.focal_mm) == pytest.approx(two_lens_focal_mm(160, 190, 4.0))
    m = report.magnification
    f_r = float(report.relay.focal_mm)
    relay_front, relay_back = report.principal_planes_mm["relay"]
    assert relay_front - report.stage_targets_mm["screen"] == pytest.approx(f_r * (1 - 1 / m))
    image = relay_back + f_r * (1 - m)
    front_c = report.principal_planes_mm["collimator"][0]
    assert front_c - image == pytest.approx(float(report.collimator.focal_mm))
    # the smaller collimator lens sets the system's clear radius
    assert collimator.radius_mm == 12.7


def test_extremal_rays_land_on_the_screen_edges():
    report = evaluate(PAPER)
    rays = extremal_rays_mm(PAPER, report)
    assert rays.shape == (4, 6, 2)
    np.testing.assert_allclose(np.abs(rays[:, -1, 1]), SCREEN_HEIGHT_MM / 2, rtol=1e-9)
    np.testing.assert_allclose(np.abs(rays[:, 0, 1]), CAMERA.pupil_mm / 2)
    heights = np.abs(rays[:, 1:3, 1]).max()
    assert heights == pytest.approx(report.collimator_ray_height_mm)


def test_a_long_collimator_vignettes_and_a_short_rail_is_too_short():
    vignetting = evaluate(
        FacilityConfig(LensSystem.single(82.8, 25.4), LensSystem.single(86.8, 6.0), CAMERA)
    )
    assert vignetting.vignetted and vignetting.lens_usage_pct > 100
    short = evaluate(replace(PAPER, limits=FacilityLimits(rail_max_mm=300.0)))
    assert "length" in short.violations


def test_collimator_only_facility_puts_the_screen_in_the_focal_plane():
    f_c = SCREEN_HEIGHT_MM / (2 * np.tan(np.radians(CAMERA.fov_deg) / 2))
    report = evaluate(FacilityConfig(LensSystem(()), LensSystem.single(f_c, 25.4), CAMERA))
    assert report.relay is None
    assert report.stage_targets_mm["collimator"] == pytest.approx(f_c)
    assert report.magnification == pytest.approx(1.0)
    assert "fov_mismatch" not in report.violations
    rays = extremal_rays_mm(
        FacilityConfig(LensSystem(()), LensSystem.single(f_c, 25.4), CAMERA), report
    )
    np.testing.assert_allclose(np.abs(rays[:, -1, 1]), SCREEN_HEIGHT_MM / 2, rtol=1e-9)


def test_bad_configurations_are_named():
    with pytest.raises(RetinaError, match="empty"):
        evaluate(FacilityConfig(LensSystem.single(80, 25.4), LensSystem(()), CAMERA))
    with pytest.raises(RetinaError, match="needs 1 gaps"):
        LensSystem((LensElement(80, 25.4), LensElement(90, 25.4)))
    with pytest.raises(RetinaError, match="diverges"):
        evaluate(FacilityConfig(LensSystem.single(-80, 25.4), LensSystem.single(86, 25.4), CAMERA))
    with pytest.raises(RetinaError, match="focal_mm"):
        CameraSpec("x", 0.0, 5.0, 0.003, 2.8)


N_BK7_D = 1.51680  # Schott's n_d of N-BK7 (587.6 nm)
LA1050 = (51.5, np.inf, 9.69)  # Thorlabs LA1050-A: R1, R2, centre thickness (mm)


def test_a_catalogue_lens_enters_as_its_prescription_and_a_typed_one_as_a_thin_lens():
    singlet = catalog_element("LA1050-A")
    assert singlet.focal_mm == pytest.approx(LA1050[0] / (N_BK7_D - 1), abs=0.01)
    assert singlet.radius_mm == pytest.approx(0.9 * 25.4)  # the clear radius, not the edge
    system = LensSystem((singlet, LensElement(150.0, 25.4)), (10.0,))
    expected = equivalent_lens(
        compose(thick_lens(*LA1050, N_BK7_D), free_space(10.0), thin_lens(150.0)), 19.69
    )
    found = system.equivalent()
    for name in ("focal_mm", "front_principal_mm", "back_principal_mm", "length_mm"):
        assert float(getattr(found, name)) == pytest.approx(
            float(getattr(expected, name)), abs=0.01
        )
    # the gap runs from the singlet's flat back vertex to the thin lens
    assert system.vertices_mm(100.0) == [
        (100.0, pytest.approx(109.69)),
        (pytest.approx(119.69),) * 2,
    ]
    # reversed, the singlet's principal planes swap ends
    reversed_lens = LensSystem((catalog_element("LA1050-A:R"),)).equivalent()
    forward = LensSystem((singlet,)).equivalent()
    assert float(reversed_lens.front_principal_mm) == pytest.approx(
        -float(forward.back_principal_mm)
    )
    assert float(forward.front_principal_mm) == pytest.approx(0.0, abs=1e-9)  # on the curve


def test_retina_final_agrees_with_the_ray_tracers_facility():
    design = load_design(DESIGN_DIR / "retina-final.toml")
    config = config_from_design(design, CAMERA)
    report = evaluate(config)
    # the search recorded the equivalent focal lengths of its groups in the design file
    assert float(report.relay.focal_mm) == pytest.approx(design.notes["relay_focal_mm"], abs=0.01)
    assert float(report.collimator.focal_mm) == pytest.approx(
        design.notes["collimator_focal_mm"], abs=0.01
    )
    model = build_facility(replace(design, sensor_height_mm=CAMERA.sensor_height_mm), 25.0, 2.8)
    assert float(report.relay.focal_mm) == pytest.approx(model.relay_focal_mm, abs=0.01)
    assert float(report.collimator.focal_mm) == pytest.approx(model.collimator_focal_mm, abs=0.01)
    assert report.magnification == pytest.approx(model.magnification, abs=1e-6)
    for role, z in (
        ("relay", model.relay_z_mm),
        ("collimator", model.collimator_z_mm),
        ("camera", model.camera_z_mm),
    ):
        assert report.stage_targets_mm[role] == pytest.approx(z, abs=0.1), role
    assert report.violations == []
    # the nominal thin-lens approximation of the same lenses is millimetres off
    thin = [
        LensSystem(
            tuple(LensElement(lens.focal_mm, lens.radius_mm) for lens in s.lenses), s.gaps_mm
        )
        for s in (config.relay, config.collimator)
    ]
    thin_report = evaluate(replace(config, relay=thin[0], collimator=thin[1]))
    assert abs(float(thin_report.relay.focal_mm) - model.relay_focal_mm) > 1.0
    # the extremal rays through the equivalent thick lenses still reach the screen's edges
    rays = extremal_rays_mm(config, report)
    np.testing.assert_allclose(np.abs(rays[:, -1, 1]), SCREEN_HEIGHT_MM / 2, rtol=1e-9)


def test_a_thin_configuration_traces_as_ideal_lenses_where_the_panel_puts_them():
    traced = PAPER.traced_design()
    assert traced.relay.parts == ("IDEAL:82.8",)
    model = build_facility(traced, CAMERA.focal_mm, CAMERA.f_number)
    report = evaluate(PAPER)
    for role, z in (("relay", model.relay_z_mm), ("collimator", model.collimator_z_mm)):
        assert report.stage_targets_mm[role] == pytest.approx(z, abs=1e-9), role
    assert report.stage_targets_mm["camera"] == pytest.approx(model.camera_z_mm, abs=1e-9)


def test_unknown_parts_and_relay_less_traces_are_named():
    with pytest.raises(RetinaError, match="unknown lens 'AC508-201-A'"):
        catalog_element("AC508-201-A")
    with pytest.raises(RetinaError, match="needs a relay"):
        FacilityConfig(LensSystem(()), LensSystem.single(54.0, 25.4), CAMERA).traced_design()


def test_moving_the_camera_recasts_the_extremal_rays_at_the_new_pupil():
    base = evaluate(PAPER)
    moved = with_camera_shift(PAPER, base, 10.0)
    assert moved.camera_distance_mm == pytest.approx(base.camera_distance_mm + 10.0)
    assert moved.stage_targets_mm["camera"] == pytest.approx(base.stage_targets_mm["camera"] + 10)
    s_ri = 82.8 * (1 - base.magnification)  # paper section 4.1
    expected = cast_extremal_rays(
        CAMERA.fov_deg, CAMERA.pupil_mm, 86.8, 25.4, s_ri, 25.4, base.camera_distance_mm + 10.0
    )
    assert moved.lens_usage_pct == pytest.approx(float(expected.lens_usage_pct), rel=1e-9)
    assert moved.lens_usage_pct > base.lens_usage_pct  # s_cam is the least-vignetting distance
    assert moved.relay_ray_height_mm == pytest.approx(float(expected.relay_ray_height_mm))
    back = with_camera_shift(PAPER, moved, 0.0)
    assert back.lens_usage_pct == pytest.approx(base.lens_usage_pct, rel=1e-9)
    assert back.stage_targets_mm == pytest.approx(base.stage_targets_mm)
