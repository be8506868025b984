"""The nominal traced twin (`sim`) against an external tracer: optiland's real chief rays of the
same placement (fixtures/optiland_twin_chief_rays.json, made by make_optiland_twin_chief_rays.py).

The nominal system is rotationally symmetric, so the stored chief rays along y give every screen
point: a point at radius r and azimuth phi has the exit tangent of height r turned by phi. The
twin's line of sight is minus that tangent, projected with the camera preset's intrinsics.
"""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from hardware.coverage import filled_height_mm
from hardware.sim import truth

REFERENCE = json.loads(
    (Path(__file__).parent / "fixtures" / "optiland_twin_chief_rays.json").read_text()
)
PITCH_MM = 0.0096
CENTRE = np.array([959.5, 599.5])  # the 1920 x 1200 screen's centre (px)
HALF_MM = np.array([960 * PITCH_MM, 600 * PITCH_MM])  # the screen's half-size
AZIMUTHS = np.radians(np.arange(0.0, 360.0, 7.5))


def test_the_fixture_traced_the_twins_placement(nominal, twin):
    """A changed placement, glass index or prescription fails here, before the values are used."""
    assert nominal.camera.preset.name == REFERENCE["camera_preset"]
    margin = nominal.settings["coverage_margin_mm"]  # the height whose image fills the sensor
    filled = filled_height_mm(nominal.display.height * PITCH_MM, margin)
    assert filled == pytest.approx(REFERENCE["screen_height_mm"], abs=1e-12)
    placed = twin.focused(REFERENCE["screen_height_mm"]).system
    stored = REFERENCE["placement"]["surfaces"]
    assert [s["label"] for s in stored] == [s.label for s in placed.surfaces]
    indices = placed.indices([REFERENCE["wavelength_nm"]])[1:, 0]
    for mine, theirs, n in zip(placed.surfaces, stored, indices, strict=True):
        assert theirs["z_mm"] == pytest.approx(mine.z_mm, abs=1e-6)
        assert theirs["curvature_per_mm"] == pytest.approx(mine.curvature, abs=1e-12)
        assert theirs["semi_diameter_mm"] == pytest.approx(mine.semi_diameter_mm, abs=1e-9)
        assert theirs["index_after"] == pytest.approx(n, abs=1e-12)
    # optiland's own vertices are where the workbench put them, and so are the bench's stages
    vertices = REFERENCE["placement"]["optiland_vertex_z_mm"]
    assert vertices == pytest.approx([s["z_mm"] for s in stored], abs=1e-6)
    screen = nominal.stages["screen"].position_mm
    targets = twin.nominal_positions_mm(REFERENCE["screen_height_mm"])
    labels = [s["label"] for s in stored]
    collimator = labels.index(twin.collimator.parts[0].split(":")[0])  # ":R": turned round
    first = {"relay": stored[0], "collimator": stored[collimator], "camera": stored[-1]}
    for role, surface in first.items():  # each group's first vertex, the camera pupil
        assert targets[role] == pytest.approx(surface["z_mm"], abs=1e-6)
        assert nominal.stages[role].position_mm - screen == pytest.approx(targets[role], abs=1e-6)
    rays = REFERENCE["chief_rays"]
    assert max(abs(r["stop_x_mm"]) + abs(r["stop_y_mm"]) for r in rays) < 1e-9  # aimed
    assert all(r["kx_over_kz"] == 0.0 for r in rays)
    clear = min(s.semi_diameter_mm for s in placed.surfaces[:-1])
    assert max(r["max_lens_height_mm"] for r in rays) < clear  # no chief ray is vignetted


def test_the_nominal_twin_maps_the_screen_as_optilands_chief_rays(nominal):
    rays = REFERENCE["chief_rays"]
    height = np.array([r["y_mm"] for r in rays])
    tangent = np.array([r["ky_over_kz"] for r in rays])
    # each stored height turned to every azimuth, kept where it lies on the screen; phi = 0 and
    # 180 degrees are the screen's vertical centre line (x = 959.5 px)
    c, s = np.cos(AZIMUTHS)[:, None], np.sin(AZIMUTHS)[:, None]
    local = np.stack([-s * height, c * height], axis=-1).reshape(-1, 2)
    exit_tangent = np.stack([-s * tangent, c * tangent], axis=-1).reshape(-1, 2)
    on_screen = np.all(np.abs(local) <= HALF_MM + 1e-9, axis=1)
    local, exit_tangent = local[on_screen], exit_tangent[on_screen]
    screen = CENTRE + local / PITCH_MM
    assert np.any(np.isclose(screen[:, 1], 1199.5)) and np.any(np.isclose(screen[:, 1], -0.5))
    assert np.ptp(np.hypot(*local.T)) == pytest.approx(9.6)  # the corners' reach is in
    los = -exit_tangent
    k = nominal.camera.intrinsics
    expected, _ = cv2.projectPoints(
        np.column_stack([los, np.ones(len(los))]), np.zeros(3), np.zeros(3),
        k.camera_matrix, k.dist_coeffs,
    )  # fmt: skip
    mapped = truth.screen_to_camera(nominal, screen)
    error_px = np.abs(mapped - expected.reshape(-1, 2)).max()
    error_rad = np.abs(truth.screen_to_camera_los(nominal, screen)[:, :2] - los).max()
    print(f"{len(screen)} points: {error_px:.2e} camera px, {error_rad:.2e} rad at most")
    assert error_px < 0.05  # the bound
    assert error_rad < 0.05 / k.camera_matrix[0, 0]
