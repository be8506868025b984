"""The two-lens paraxial model against hand-derived numbers and the thin-lens equation."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.paraxial import (
    fov_served_deg,
    imaging_from_positions,
    magnification,
    paraxial_layout,
    single_lens_fov_deg,
)

focal = st.floats(20.0, 400.0)
fov = st.floats(0.5, 60.0)


def test_paper_design_at_20_degrees_by_hand():
    # tan(10 deg) = 0.176327; M = -2 * 86.8 / 11.75 * 0.176327 = -2.6052
    # s_sr = 82.8 (1 + 1/2.6052) = 114.58; s_ri = 82.8 * 3.6052 = 298.51; total + 86.8 = 499.89
    layout = paraxial_layout(82.8, 86.8, 20.0)
    assert layout.magnification == pytest.approx(-2.605, abs=1e-3)
    assert layout.screen_to_relay_mm == pytest.approx(114.6, abs=0.1)
    assert layout.relay_to_image_mm == pytest.approx(298.5, abs=0.1)
    assert layout.image_to_collimator_mm == pytest.approx(86.8)
    assert layout.screen_to_collimator_mm == pytest.approx(499.9, abs=0.1)
    assert layout.relay_to_collimator_mm == pytest.approx(385.3, abs=0.1)


def test_magnification_signature_used_by_calibration_and_gui():
    assert magnification(86.8, 20.0) == pytest.approx(magnification(86.8, 20.0, 11.75))
    assert magnification(collimator_focal_mm=86.8, fov_deg=20.0, screen_height_mm=5.875) == (
        pytest.approx(2 * magnification(86.8, 20.0))
    )


def test_layout_broadcasts_over_grids():
    f_r = np.linspace(50, 150, 5)[:, None, None]
    f_c = np.linspace(50, 150, 4)[None, :, None]
    fovs = np.array([4.0, 10.0, 22.0])
    layout = paraxial_layout(f_r, f_c, fovs)
    assert layout.screen_to_collimator_mm.shape == (5, 4, 3)
    single = paraxial_layout(f_r[3, 0, 0], f_c[0, 2, 0], fovs[1])
    assert layout.screen_to_collimator_mm[3, 2, 1] == pytest.approx(single.screen_to_collimator_mm)


@given(focal, focal, fov)
def test_thin_lens_equation_holds(f_r, f_c, fov_deg):
    layout = paraxial_layout(f_r, f_c, fov_deg)
    inverse = 1 / layout.screen_to_relay_mm + 1 / layout.relay_to_image_mm
    assert inverse == pytest.approx(1 / f_r, rel=1e-10)
    assert -layout.relay_to_image_mm / layout.screen_to_relay_mm == pytest.approx(
        layout.magnification, rel=1e-10
    )


@given(focal, fov)
def test_fov_served_inverts_magnification(f_c, fov_deg):
    assert fov_served_deg(f_c, magnification(f_c, fov_deg)) == pytest.approx(fov_deg, rel=1e-10)


def test_imaging_at_designed_positions_is_in_focus():
    layout = paraxial_layout(82.8, 86.8, 12.0)
    screen = 10.0
    relay = screen + layout.screen_to_relay_mm
    collimator = relay + layout.relay_to_collimator_mm
    imaging = imaging_from_positions(82.8, 86.8, screen, relay, collimator)
    assert imaging.magnification == pytest.approx(layout.magnification, rel=1e-12)
    assert imaging.defocus_mm == pytest.approx(0.0, abs=1e-9)
    assert imaging.fov_served_deg == pytest.approx(12.0, rel=1e-12)
    assert imaging.image_position_mm == pytest.approx(relay + layout.relay_to_image_mm)


def test_imaging_reports_defocus_and_new_fov_when_a_stage_moves():
    layout = paraxial_layout(82.8, 86.8, 12.0)
    relay = float(layout.screen_to_relay_mm) + 2.0  # relay moved 2 mm away from the screen
    collimator = float(layout.screen_to_collimator_mm)
    imaging = imaging_from_positions(82.8, 86.8, 0.0, relay, collimator)
    s_ri = 1 / (1 / 82.8 - 1 / relay)
    assert imaging.relay_to_image_mm == pytest.approx(s_ri)
    assert imaging.defocus_mm == pytest.approx(relay + s_ri - (collimator - 86.8))
    assert imaging.defocus_mm < 0  # the image moves towards the relay
    assert imaging.fov_served_deg < 12.0  # a weaker magnification serves a narrower camera


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((-86.8, 20.0), "collimator focal"),
        ((86.8, 0.0), "field of view"),
        ((86.8, 180.0), "field of view"),
        ((86.8, np.nan), "field of view"),
    ],
)
def test_bad_input_names_the_problem(args, word):
    with pytest.raises(RetinaError, match=word):
        magnification(*args)


def test_bad_stage_positions_are_explained():
    with pytest.raises(RetinaError, match="move the relay away"):
        imaging_from_positions(82.8, 86.8, 0.0, 50.0, 500.0)
    with pytest.raises(RetinaError, match="after the relay"):
        imaging_from_positions(82.8, 86.8, 0.0, 120.0, 100.0)
    with pytest.raises(RetinaError, match="relay focal"):
        paraxial_layout(0.0, 86.8, 10.0)


def test_single_lens_facility_fov():
    # the screen's short side in the focal plane of a 100 mm collimator: 2 atan(11.75 / 200)
    assert single_lens_fov_deg(100.0) == pytest.approx(6.7245, abs=1e-4)
    # a relay at unit magnification serves the same camera as the single lens
    assert fov_served_deg(100.0, magnification(100.0, 6.7245)) == pytest.approx(6.7245)
    assert magnification(100.0, single_lens_fov_deg(100.0)) == pytest.approx(-1.0)
