"""ABCD matrices, equivalent lenses and stage positions against textbook optics."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.lens_systems import (
    compose,
    equivalent_lens,
    free_space,
    iterated_focal_mm,
    stage_positions,
    thick_lens,
    thin_lens,
    thin_lens_equivalent,
    thin_lens_system,
    two_lens_focal_mm,
)
from retina_gui.core.preliminary.paraxial import paraxial_layout
from retina_gui.core.preliminary.vignetting import cast_extremal_rays

# Converging or diverging lenses of 25-500 mm and gaps up to 60 mm; systems of 2 to 5 lenses.
signed_focal = st.one_of(st.floats(25.0, 500.0), st.floats(-500.0, -25.0))
gap = st.floats(0.0, 60.0)
systems = st.integers(2, 5).flatmap(
    lambda n: st.tuples(
        st.lists(signed_focal, min_size=n, max_size=n),
        st.lists(gap, min_size=n - 1, max_size=n - 1),
    )
)


def test_single_thin_lens_is_its_own_equivalent():
    lens = equivalent_lens(thin_lens(75.0))
    assert lens.focal_mm == pytest.approx(75.0)
    assert lens.front_principal_mm == pytest.approx(0.0, abs=1e-12)
    assert lens.back_principal_mm == pytest.approx(0.0, abs=1e-12)
    assert lens.back_focal_mm == pytest.approx(75.0)
    assert lens.front_focal_mm == pytest.approx(-75.0)  # the front focal point lies before the lens


def test_two_thin_lenses_by_hand():
    # f1 = 100, f2 = 50, d = 30: 1/f = 1/100 + 1/50 - 30/5000 = 0.024 -> f = 41.667 mm
    # back principal plane -f d / f1 = -12.5 mm, front principal plane +f d / f2 = +25 mm
    lens = thin_lens_equivalent([100.0, 50.0], [30.0])
    assert lens.focal_mm == pytest.approx(41.6667, abs=1e-4)
    assert lens.back_principal_mm == pytest.approx(-12.5)
    assert lens.front_principal_mm == pytest.approx(25.0)
    assert lens.back_focal_mm == pytest.approx(41.6667 - 12.5, abs=1e-4)
    assert lens.length_mm == pytest.approx(30.0)


@given(systems)
def test_iterated_two_lens_formula_equals_abcd_focal_length(system):
    focals, gaps = system
    matrix = thin_lens_system(focals, gaps)
    leading = [thin_lens_system(focals[:n], gaps[: n - 1]) for n in range(2, len(focals) + 1)]
    if min(abs(group[1, 0]) for group in leading) < 1e-6:
        return  # a nearly afocal leading group: the iterated formula has no equivalent lens
    assert iterated_focal_mm(focals, gaps) == pytest.approx(
        equivalent_lens(matrix).focal_mm, rel=1e-6
    )


@given(systems)
def test_back_focal_point_focuses_a_parallel_beam(system):
    focals, gaps = system
    matrix = thin_lens_system(focals, gaps)
    if abs(matrix[1, 0]) < 1e-6:
        return
    lens = equivalent_lens(matrix)
    y, _ = compose(matrix, free_space(lens.back_focal_mm)) @ np.array([1.0, 0.0])
    assert y == pytest.approx(0.0, abs=1e-6)


def test_thick_lens_matches_lensmaker_equation():
    # biconvex N-BK7-like singlet: R1 = 50, R2 = -50, t = 8, n = 1.5
    # 1/f = (n-1) (1/R1 - 1/R2 + (n-1) t / (n R1 R2)) = 0.5 (0.04 - 0.0010667) -> f = 51.37 mm
    lens = equivalent_lens(thick_lens(50.0, -50.0, 8.0, 1.5), length_mm=8.0)
    assert lens.focal_mm == pytest.approx(1 / (0.5 * (0.04 - 0.5 * 8 / (1.5 * 2500))), rel=1e-9)
    # principal planes: h = -f (n-1) t / (n R2) = +2.74 mm, h' = -f (n-1) t / (n R1) = -2.74 mm
    assert lens.front_principal_mm == pytest.approx(-lens.focal_mm * 0.5 * 8 / (1.5 * -50.0))
    assert lens.back_principal_mm == pytest.approx(-lens.focal_mm * 0.5 * 8 / (1.5 * 50.0))
    assert lens.front_principal_mm == pytest.approx(2.74, abs=0.01)


def test_matrices_broadcast_over_catalogues():
    focals = np.array([50.0, 75.0, 100.0])
    lens = thin_lens_equivalent([focals[:, None], focals[None, :]], [10.0])
    assert lens.focal_mm.shape == (3, 3)
    assert lens.focal_mm[1, 2] == pytest.approx(two_lens_focal_mm(75.0, 100.0, 10.0))


def test_thin_lens_stage_positions_reduce_to_the_paraxial_layout():
    relay, collimator = thin_lens_equivalent([82.8]), thin_lens_equivalent([86.8])
    positions = stage_positions(relay, collimator, 20.0, screen_position_mm=5.0)
    layout = paraxial_layout(82.8, 86.8, 20.0)
    assert positions.relay_mount_mm == pytest.approx(5.0 + layout.screen_to_relay_mm)
    assert positions.collimator_mount_mm == pytest.approx(5.0 + layout.screen_to_collimator_mm)


def test_stage_positions_image_the_screen_and_collimate_with_thick_systems():
    relay_focals, relay_gaps = [150.0, 200.0, 400.0], [6.0, 12.0]
    collimator_focals, collimator_gaps = [160.0, 190.0], [8.0]
    relay = thin_lens_equivalent(relay_focals, relay_gaps)
    collimator = thin_lens_equivalent(collimator_focals, collimator_gaps)
    positions = stage_positions(relay, collimator, 14.0, relay_mount_offset_mm=9.0)
    # screen -> relay first vertex -> relay -> relayed image must image (B = 0) with A = M
    to_image = compose(
        free_space(positions.relay_first_vertex_mm - positions.screen_mm),
        thin_lens_system(relay_focals, relay_gaps),
        free_space(positions.relayed_image_mm - positions.relay_first_vertex_mm - relay.length_mm),
    )
    assert to_image[0, 1] == pytest.approx(0.0, abs=1e-9)
    assert to_image[0, 0] == pytest.approx(positions.magnification, rel=1e-9)
    # relayed image -> collimator: any ray from an image point leaves parallel (D = 0)
    to_camera = compose(
        free_space(positions.collimator_first_vertex_mm - positions.relayed_image_mm),
        thin_lens_system(collimator_focals, collimator_gaps),
    )
    assert to_camera[1, 1] == pytest.approx(0.0, abs=1e-12)
    assert positions.relay_mount_mm == pytest.approx(positions.relay_first_vertex_mm + 9.0)
    assert positions.collimator_last_vertex_mm == pytest.approx(
        positions.collimator_first_vertex_mm + 8.0
    )


def test_bad_systems_are_explained():
    with pytest.raises(RetinaError, match="n - 1 gaps"):
        thin_lens_system([50.0, 60.0], [])
    with pytest.raises(RetinaError, match="afocal"):
        equivalent_lens(thin_lens_system([50.0, 50.0], [100.0]))
    with pytest.raises(RetinaError, match="non-zero focal"):
        thin_lens(0.0)
    with pytest.raises(RetinaError, match="first 3 lenses form an afocal group"):
        iterated_focal_mm([25.0, 25.0, 25.0, 25.0], [25.0, 25.0, 0.0])
    with pytest.raises(RetinaError, match="at least one"):
        compose()
    diverging = thin_lens_equivalent([-100.0])
    with pytest.raises(RetinaError, match="relay equivalent focal"):
        stage_positions(diverging, thin_lens_equivalent([86.8]), 10.0)


def test_the_camera_pupil_sits_s_cam_after_the_collimator():
    relay, collimator = thin_lens_equivalent([82.8]), thin_lens_equivalent([86.8])
    positions = stage_positions(relay, collimator, 20.0, screen_position_mm=5.0)
    layout = paraxial_layout(82.8, 86.8, 20.0)
    # the README's paraxial example: s_cam 102.38 mm at the optimum, L%max 90.76 %
    assert positions.camera_distance_mm == pytest.approx(102.38, abs=0.01)
    assert positions.camera_pupil_mm == pytest.approx(
        5.0 + layout.screen_to_collimator_mm + 102.38, abs=0.01
    )
    rays = cast_extremal_rays(20.0, 10.0, 86.8, 25.4, layout.relay_to_image_mm, 25.4)
    assert positions.camera_distance_mm == pytest.approx(rays.camera_distance_mm)
    # thick collimator: measured from its back principal plane, not its last vertex
    thick = thin_lens_equivalent([160.0, 190.0], [8.0])
    placed = stage_positions(relay, thick, 14.0, camera_distance_mm=40.0)
    back_plane = placed.collimator_last_vertex_mm + thick.back_principal_mm
    assert thick.back_principal_mm < -1.0
    assert placed.camera_pupil_mm == pytest.approx(back_plane + 40.0)
    with pytest.raises(RetinaError, match="camera pupil"):
        stage_positions(relay, thick, 14.0, camera_distance_mm=-1.0)
