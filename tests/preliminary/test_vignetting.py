"""The vignetting cast against hand numbers, an ABCD ray trace and a brute-force s_cam search."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.lens_systems import compose, free_space, thin_lens
from retina_gui.core.preliminary.paraxial import paraxial_layout
from retina_gui.core.preliminary.vignetting import (
    cast_extremal_rays,
    collimator_ray_height_mm,
    optimal_camera_distance_mm,
    relay_ray_height_mm,
)

focal = st.floats(30.0, 300.0)
fov = st.floats(1.0, 40.0)
pupil = st.floats(1.0, 30.0)
radius = st.floats(5.0, 40.0)


def traced_heights(s_cam, fov_deg, pupil_mm, relay_to_image_mm, f_c):
    """Four extremal rays from the camera pupil, propagated with matrix products."""
    t = np.tan(np.radians(fov_deg) / 2)
    rays = np.array([[y, u] for y in (-pupil_mm / 2, pupil_mm / 2) for u in (-t, t)]).T
    at_collimator = free_space(s_cam) @ rays
    at_relay = (
        compose(free_space(s_cam), thin_lens(f_c), free_space(relay_to_image_mm + f_c)) @ rays
    )
    return np.abs(at_collimator[0]).max(), np.abs(at_relay[0]).max()


def test_paper_design_at_20_degrees_by_hand():
    # k = s_ri/f_c = 298.51/86.8 = 3.4391, D = 385.31, t = 0.176327, h = 5, R_r = R_c = 25.4
    # crossing s = (R_c (k h + t D) - R_r h) / (t (R_r + k R_c)) = 2035.4 / 19.881 = 102.38 mm
    # (before the vertex D/k = 112.04 mm); r_c = 102.38 t + 5 = 23.05 mm; L%max = 90.76
    layout = paraxial_layout(82.8, 86.8, 20.0)
    rays = cast_extremal_rays(20.0, 10.0, 86.8, 25.4, layout.relay_to_image_mm, 25.4)
    assert rays.camera_distance_mm == pytest.approx(102.38, abs=0.01)
    assert rays.collimator_ray_height_mm == pytest.approx(23.05, abs=0.01)
    assert rays.relay_ray_height_mm == pytest.approx(23.05, abs=0.01)
    assert rays.lens_usage_pct == pytest.approx(90.76, abs=0.01)
    assert not rays.vignetted


@given(focal, focal, fov, pupil, st.floats(0.0, 400.0))
def test_closed_form_heights_equal_an_abcd_ray_trace(f_r, f_c, fov_deg, pupil_mm, s_cam):
    s_ri = float(paraxial_layout(f_r, f_c, fov_deg).relay_to_image_mm)
    traced_c, traced_r = traced_heights(s_cam, fov_deg, pupil_mm, s_ri, f_c)
    assert collimator_ray_height_mm(s_cam, fov_deg, pupil_mm) == pytest.approx(traced_c, rel=1e-9)
    assert relay_ray_height_mm(s_cam, fov_deg, pupil_mm, s_ri, f_c) == pytest.approx(
        traced_r, rel=1e-9, abs=1e-9
    )


@given(focal, focal, fov, pupil, radius, radius)
def test_closed_form_camera_distance_equals_brute_force(f_r, f_c, fov_deg, pupil_mm, r_r, r_c):
    s_ri = float(paraxial_layout(f_r, f_c, fov_deg).relay_to_image_mm)
    best = cast_extremal_rays(fov_deg, pupil_mm, f_c, r_c, s_ri, r_r)
    vertex = (s_ri + f_c) * f_c / s_ri
    grid = np.linspace(0.0, 2 * vertex, 200_001)
    usage = 100 * np.maximum(
        collimator_ray_height_mm(grid, fov_deg, pupil_mm) / r_c,
        relay_ray_height_mm(grid, fov_deg, pupil_mm, s_ri, f_c) / r_r,
    )
    assert best.lens_usage_pct <= usage.min() + 1e-9
    step = grid[1] - grid[0]
    assert best.camera_distance_mm == pytest.approx(grid[usage.argmin()], abs=2 * step)


def test_camera_distance_is_clipped_at_the_collimator():
    # a huge relay: the collimator height rules from s = 0 on, so s_cam = 0
    s = optimal_camera_distance_mm(10.0, 10.0, 300.0, 86.8, 1e6, 25.4)
    assert s == 0.0
    # a huge collimator: the relay height rules and its minimum is at the vertex D / k
    s = optimal_camera_distance_mm(10.0, 10.0, 300.0, 86.8, 25.4, 1e6)
    assert s == pytest.approx((300.0 + 86.8) * 86.8 / 300.0)


def test_single_lens_facility_has_no_relay():
    rays = cast_extremal_rays(10.0, 10.0, 100.0, 12.7)
    assert rays.relay_ray_height_mm is None
    assert rays.camera_distance_mm == 0.0
    assert rays.lens_usage_pct == pytest.approx(100 * 5.0 / 12.7)
    far = cast_extremal_rays(10.0, 10.0, 100.0, 12.7, camera_distance_mm=100.0)
    assert far.collimator_ray_height_mm == pytest.approx(100.0 * np.tan(np.radians(5.0)) + 5.0)
    assert far.vignetted  # 13.75 mm > 12.7 mm


def test_vectorised_cast_matches_scalar_casts():
    fovs = np.array([4.0, 13.0, 22.0])
    s_ri = paraxial_layout(82.8, 86.8, fovs).relay_to_image_mm
    rays = cast_extremal_rays(fovs, 10.0, 86.8, 12.7, s_ri, 25.4)
    for i, fov_deg in enumerate(fovs):
        one = cast_extremal_rays(fov_deg, 10.0, 86.8, 12.7, s_ri[i], 25.4)
        assert rays.lens_usage_pct[i] == pytest.approx(one.lens_usage_pct)
    assert rays.vignetted.tolist() == [False, True, True]


def test_bad_input_is_explained():
    with pytest.raises(RetinaError, match="pupil"):
        cast_extremal_rays(10.0, -1.0, 86.8, 25.4)
    with pytest.raises(RetinaError, match="or neither"):
        cast_extremal_rays(10.0, 10.0, 86.8, 25.4, relay_to_image_mm=300.0)
    with pytest.raises(RetinaError, match=">= 0 mm"):
        cast_extremal_rays(10.0, 10.0, 86.8, 25.4, camera_distance_mm=-5.0)
