"""Camera envelope: sensor formats, FoV and pupil per camera, classes and L%max per cell."""

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.envelope import (
    camera_envelope,
    camera_fov_deg,
    load_camera_envelope,
    sensor_diagonals_mm,
    sensor_focal_ranges_mm,
)
from retina_gui.core.preliminary.feasibility import DesignClass, FacilityLimits, feasibility_map
from retina_gui.core.preliminary.paraxial import paraxial_layout
from retina_gui.core.preliminary.vignetting import collimator_ray_height_mm, relay_ray_height_mm

FOCALS = np.linspace(10.0, 100.0, 19)
DIAGONALS = np.array([6.0, 8.0, 8.93, 11.0, 16.0])


def test_standard_sensor_diagonals():
    diagonals = sensor_diagonals_mm()
    expected = {'1/3"': 6.0, '1/2"': 8.0, '1/1.8"': 8.93, '2/3"': 11.0, '1"': 16.0}
    assert diagonals.keys() == expected.keys()
    for name, value in expected.items():
        assert diagonals[name] == pytest.approx(value, abs=0.01)


def test_camera_fov_by_hand():
    # 25 mm objective on a 1/1.8" sensor: 2 atan(8.93 / 50) = 20.25 deg
    assert camera_fov_deg(25.0, 8.93) == pytest.approx(20.25, abs=0.01)
    assert camera_fov_deg(12.0, 2 * 12.0) == pytest.approx(90.0)


def test_envelope_cells_match_a_brute_force_cast():
    envelope = camera_envelope(82.8, 86.8, FOCALS, DIAGONALS)
    assert envelope.classes.shape == (19, 5)
    assert envelope.pupil_mm == pytest.approx(FOCALS / 2.8)
    i, j = 3, 2  # 25 mm, 1/1.8"
    fov = envelope.fov_deg[i, j]
    pupil = 25.0 / 2.8
    s_ri = paraxial_layout(82.8, 86.8, fov).relay_to_image_mm
    grid = np.linspace(0.0, 300.0, 300_001)
    usage = 100 * np.maximum(
        collimator_ray_height_mm(grid, fov, pupil) / 25.4,
        relay_ray_height_mm(grid, fov, pupil, s_ri, 86.8) / 25.4,
    )
    assert envelope.lens_usage_pct[i, j] <= usage.min() + 1e-9
    assert envelope.lens_usage_pct[i, j] == pytest.approx(usage.min(), abs=1e-3)
    assert envelope.camera_distance_mm[i, j] == pytest.approx(grid[usage.argmin()], abs=2e-3)
    assert envelope.classes[i, j] == DesignClass.FEASIBLE


def test_envelope_agrees_with_the_feasibility_constraints():
    envelope = camera_envelope(82.8, 86.8, FOCALS, DIAGONALS)
    vignetted = envelope.lens_usage_pct > 100
    geometric = (envelope.classes != DesignClass.FEASIBLE) & (
        envelope.classes != DesignClass.VIGNETTING
    )
    assert np.array_equal(envelope.classes == DesignClass.VIGNETTING, vignetted & ~geometric)
    # a camera inside the 4-22 deg requirement with a 10 mm pupil is served (the map says so)
    assert feasibility_map([82.8], [86.8]).classes[0, 0] == DesignClass.FEASIBLE
    served = camera_envelope(82.8, 86.8, [28.0], [8.0], f_number=2.8)  # 16.3 deg, 10 mm pupil
    assert served.classes[0, 0] == DesignClass.FEASIBLE
    # short focal lengths on big sensors exceed the FoV the gaps allow
    assert envelope.classes[0, -1] == DesignClass.GAP_SCREEN_RELAY


def test_larger_pupils_use_more_of_the_lenses():
    fast = camera_envelope(82.8, 86.8, FOCALS, DIAGONALS, f_number=1.4)
    slow = camera_envelope(82.8, 86.8, FOCALS, DIAGONALS, f_number=4.0)
    assert np.all(fast.lens_usage_pct > slow.lens_usage_pct)
    assert np.count_nonzero(fast.classes == 0) < np.count_nonzero(slow.classes == 0)


def test_envelope_round_trips_through_npz(tmp_path):
    limits = FacilityLimits(collimator_radius_mm=12.7)
    envelope = camera_envelope(82.8, 86.8, FOCALS, DIAGONALS, f_number=2.0, limits=limits)
    envelope.save(tmp_path / "envelope.npz")
    loaded = load_camera_envelope(tmp_path / "envelope.npz")
    assert loaded.limits == limits
    assert loaded.f_number == 2.0
    assert np.array_equal(loaded.classes, envelope.classes)
    assert np.allclose(loaded.lens_usage_pct, envelope.lens_usage_pct)
    feasibility_map([82.8], [86.8]).save(tmp_path / "map.npz")
    with pytest.raises(RetinaError, match="not a 'camera_envelope'"):
        load_camera_envelope(tmp_path / "map.npz")


def test_bad_cameras_are_explained():
    with pytest.raises(RetinaError, match="f-number"):
        camera_envelope(82.8, 86.8, FOCALS, DIAGONALS, f_number=-2.0)
    with pytest.raises(RetinaError, match="sensor diagonal"):
        camera_fov_deg(25.0, 0.0)
    with pytest.raises(RetinaError, match="sensor diagonal axis must be"):
        camera_envelope(82.8, 86.8, FOCALS, [[6.0, 8.0]])


def test_sensor_focal_ranges_bound_the_served_cameras():
    focals = np.linspace(5.0, 100.0, 96)
    ranges = sensor_focal_ranges_mm(82.8, 86.8, focals)
    diagonals = sensor_diagonals_mm()
    assert ranges['1"'] is None
    for name, span in ranges.items():
        envelope = camera_envelope(82.8, 86.8, focals, [diagonals[name]])
        served = focals[envelope.classes[:, 0] == DesignClass.FEASIBLE]
        assert span == ((served.min(), served.max()) if served.size else None)
    short, long = ranges['1/3"']
    assert short == 12.0  # 28.1 deg through a 4.3 mm pupil: L%max just under 100
    just_wider = camera_envelope(82.8, 86.8, [short - 1.0], [6.0])  # 30.4 deg
    assert just_wider.classes[0, 0] == DesignClass.VIGNETTING
    assert long == 100.0  # narrow cameras fit up to the end of the sampled axis
