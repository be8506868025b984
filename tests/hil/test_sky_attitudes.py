"""Camera attitudes: random (uniform, reproducible per frame), files (round trip, errors), the
ra/dec/roll convention, and slews with their exposure sub-steps."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky.attitudes import (
    exposure_attitudes,
    exposure_times,
    from_ra_dec_roll,
    load_attitude_file,
    ra_dec_roll,
    random_attitude,
    random_attitudes,
    slew_attitude,
    write_attitude_file,
)
from retina_gui.core.hil.sky.catalogue import unit_vectors


def axes_in_icrs(attitude):
    """Camera +x, +y, +z in ICRS: the rows of [BN]."""
    return attitude.as_matrix().reshape(-1, 3, 3)


def test_random_attitudes_are_uniform():
    axes = axes_in_icrs(random_attitudes(11, range(4000)))
    for axis in range(3):
        for component in range(3):
            values = axes[:, axis, component]
            assert abs(values.mean()) < 4 * np.sqrt(1 / 3 / len(values))
            assert values.var() == pytest.approx(1 / 3, abs=0.025)
    roll = ra_dec_roll(random_attitudes(11, range(4000)))[:, 2]
    assert np.histogram(roll, bins=8, range=(-180, 180))[0].min() > 400


def test_random_attitude_of_a_frame_depends_on_seed_and_frame_alone():
    a = random_attitude(7, 5)
    assert np.allclose(a.as_quat(), random_attitude(7, 5).as_quat())
    assert np.allclose(random_attitudes(7, [3, 5, 9])[1].as_quat(), a.as_quat())
    assert not np.allclose(random_attitude(7, 6).as_quat(), a.as_quat())
    assert not np.allclose(random_attitude(8, 5).as_quat(), a.as_quat())


def test_ra_dec_roll_convention():
    ra, dec = np.radians(30.0), np.radians(40.0)
    east = np.array([-np.sin(ra), np.cos(ra), 0])
    north = np.array([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)])
    x, y, z = axes_in_icrs(from_ra_dec_roll(30, 40, 0))[0]
    assert np.allclose(z, unit_vectors(ra, dec)) and np.allclose([x, y], [east, north])
    x, y, z = axes_in_icrs(from_ra_dec_roll(30, 40, 90))[0]
    assert np.allclose([x, y], [north, -east])  # a positive roll takes +x towards north
    star = unit_vectors(ra, dec)  # the star at the boresight is on the optical axis
    assert np.allclose(from_ra_dec_roll(30, 40, 17).apply(star), [[0, 0, 1]])


def test_ra_dec_roll_round_trip():
    values = np.array([[0, 0, 0], [359, -89, 179], [123.4, 56.7, -89.1], [10, 90, 20]])
    back = ra_dec_roll(from_ra_dec_roll(*values.T))
    assert np.allclose(back[:3], values[:3], atol=1e-9)
    assert back[3, 1] == pytest.approx(90)
    attitudes = random_attitudes(2, range(50))
    again = from_ra_dec_roll(*ra_dec_roll(attitudes).T)
    assert np.allclose((again * attitudes.inv()).magnitude(), 0, atol=1e-9)


@pytest.mark.parametrize("form", ["quaternion", "ra_dec_roll"])
def test_attitude_file_round_trip(tmp_path, form):
    attitudes = random_attitudes(4, range(25))
    path = write_attitude_file(tmp_path / f"{form}.csv", attitudes, form)
    back = load_attitude_file(path, frames=25)
    assert len(back) == 25
    assert np.max((back * attitudes.inv()).magnitude()) < 1e-12


def test_quaternion_file_is_read_scalar_last_and_normalised(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text("q_x,q_y,q_z,q_w\n0,0,0.7071068,0.7071068\n 0, 0, 0, 1.0004\n")
    attitudes = load_attitude_file(path)
    assert np.allclose(attitudes[0].as_rotvec(), [0, 0, np.pi / 2], atol=1e-6)
    assert np.allclose(attitudes[1].as_quat(), [0, 0, 0, 1])


@pytest.mark.parametrize(
    "text, message",
    [
        ("qx,qy,qz,qw\n0,0,0,1\n", "line 1: the header must be q_x,q_y,q_z,q_w or"),
        ("q_x,q_y,q_z,q_w\n0,0,0,1\n0,0,0,1.1\n", "line 3: the quaternion's norm is 1.1"),
        ("q_x,q_y,q_z,q_w\n0,0,0,1\n0,0,nan,1\n", "line 3, column q_z: 'nan' is not finite"),
        ("q_x,q_y,q_z,q_w\n0,0,1\n", "line 2: 3 fields, the header has 4"),
        ("ra_deg,dec_deg,roll_deg\n0,x,0\n", "line 2, column dec_deg: 'x' is not a number"),
        ("ra_deg,dec_deg,roll_deg\n0,0,0\n1,91,0\n", "line 3, column dec_deg: 91.0 is outside"),
        ("ra_deg,dec_deg,roll_deg\n0,0,0\n", "1 attitudes, the campaign has 3 frames"),
        ("ra_deg,dec_deg,roll_deg\n", "0 attitudes, the campaign has 3 frames"),
        ("", "line 1: the header must be"),
    ],
)
def test_attitude_file_errors(tmp_path, text, message):
    path = tmp_path / "attitudes.csv"
    path.write_text(text)
    with pytest.raises(RetinaError, match=message) as error:
        load_attitude_file(path, frames=3)
    assert str(path) in str(error.value)


def test_an_empty_attitude_file_without_frames(tmp_path):
    path = tmp_path / "attitudes.csv"
    path.write_text("q_x,q_y,q_z,q_w\n")
    with pytest.raises(RetinaError, match="has no attitude"):
        load_attitude_file(path)


def test_slew_turns_at_the_rate_and_stars_move_against_it():
    start = random_attitude(0, 0)
    rate = np.array([0.0, 0.5, 0.0])  # deg/s about the camera +y: the boresight turns to +x
    assert np.allclose(slew_attitude(start, rate, 0.0).as_quat(), start.as_quat())
    later = slew_attitude(start, rate, [2.0, 4.0])
    assert np.allclose(np.degrees((later * start.inv()).magnitude()), [1.0, 2.0])
    star_at_boresight = start.inv().apply([0, 0, 1])
    seen = later.apply(star_at_boresight)
    assert np.all(seen[:, 0] < 0) and np.allclose(seen[:, 1], 0)
    assert np.allclose(np.degrees(np.arctan2(-seen[:, 0], seen[:, 2])), [1.0, 2.0])
    composed = slew_attitude(slew_attitude(start, rate, 1.5)[0], rate, 2.5)
    assert np.allclose((composed * slew_attitude(start, rate, 4.0).inv()).magnitude(), 0)


def test_exposure_substeps_centre_on_the_frame_attitude():
    start = random_attitude(1, 0)
    rate = [0.2, -0.1, 1.0]
    times = exposure_times(0.5, 3, 0.1, 5)
    assert np.allclose(times, 1.5 + np.array([0.01, 0.03, 0.05, 0.07, 0.09]))
    steps = exposure_attitudes(start, rate, 0.5, 3, 0.1, 5)
    middle = slew_attitude(start, rate, 1.5 + 0.05)
    assert len(steps) == 5 and np.allclose((steps[2] * middle.inv()).magnitude(), 0)
    assert len(exposure_attitudes(start, rate, 0.5, 3, 0.0, 1)) == 1


@pytest.mark.parametrize(
    "call",
    [
        lambda: slew_attitude(Rotation.identity(), [1, 2], 0.0),
        lambda: slew_attitude(Rotation.identity(), [1, np.nan, 0], 0.0),
        lambda: exposure_times(0.0, 0, 0.1, 3),
        lambda: exposure_times(1.0, 0, -0.1, 3),
        lambda: exposure_times(1.0, 0, 0.1, 0),
        lambda: write_attitude_file("x.csv", Rotation.identity(), "euler"),
    ],
)
def test_slew_arguments_are_checked(call):
    with pytest.raises(RetinaError):
        call()
