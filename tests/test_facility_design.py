"""Facility configurations: equivalent lenses, stage targets, extremal rays (sections 4.1-4.3)."""

from dataclasses import replace

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.facility_design import (
    CameraSpec,
    FacilityDesign,
    LensElement,
    LensSystem,
    evaluate,
    extremal_rays_mm,
)
from retina_gui.core.feasibility import FacilityLimits
from retina_gui.core.lens_systems import two_lens_focal_mm
from retina_gui.core.paraxial import SCREEN_HEIGHT_MM

CAMERA = CameraSpec("cam-25mm", 25.0, 1536 * 0.00345, 0.00345, 2.8)
PAPER = FacilityDesign(LensSystem.single(82.8, 25.4), LensSystem.single(86.8, 25.4), CAMERA)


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
    report = evaluate(FacilityDesign(relay, collimator, CAMERA))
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
        FacilityDesign(LensSystem.single(82.8, 25.4), LensSystem.single(86.8, 6.0), CAMERA)
    )
    assert vignetting.vignetted and vignetting.lens_usage_pct > 100
    short = evaluate(replace(PAPER, limits=FacilityLimits(rail_max_mm=300.0)))
    assert "length" in short.violations


def test_collimator_only_facility_puts_the_screen_in_the_focal_plane():
    f_c = SCREEN_HEIGHT_MM / (2 * np.tan(np.radians(CAMERA.fov_deg) / 2))
    report = evaluate(FacilityDesign(LensSystem(()), LensSystem.single(f_c, 25.4), CAMERA))
    assert report.relay is None
    assert report.stage_targets_mm["collimator"] == pytest.approx(f_c)
    assert report.magnification == pytest.approx(1.0)
    assert "fov_mismatch" not in report.violations
    rays = extremal_rays_mm(
        FacilityDesign(LensSystem(()), LensSystem.single(f_c, 25.4), CAMERA), report
    )
    np.testing.assert_allclose(np.abs(rays[:, -1, 1]), SCREEN_HEIGHT_MM / 2, rtol=1e-9)


def test_bad_configurations_are_named():
    with pytest.raises(RetinaError, match="empty"):
        evaluate(FacilityDesign(LensSystem.single(80, 25.4), LensSystem(()), CAMERA))
    with pytest.raises(RetinaError, match="needs 1 gaps"):
        LensSystem((LensElement(80, 25.4), LensElement(90, 25.4)))
    with pytest.raises(RetinaError, match="diverges"):
        evaluate(FacilityDesign(LensSystem.single(-80, 25.4), LensSystem.single(86, 25.4), CAMERA))
    with pytest.raises(RetinaError, match="focal_mm"):
        CameraSpec("x", 0.0, 5.0, 0.003, 2.8)
