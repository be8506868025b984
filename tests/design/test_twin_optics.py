"""The traced twin (`sim`: retina-final with the 25 mm camera) against the core's own tracer: its
nominal map is the design's real chief rays, its stages start where the lens panel puts them, a
stage move changes magnification and blur as the traced lenses say, the mounting errors are
drawn per element."""

from contextlib import closing
from dataclasses import replace

import cv2
import numpy as np
import pytest

from hardware.coverage import filled_height_mm
from hardware.profile import load_bench
from hardware.sim import truth
from hardware.twin_optics import Mounting, TwinPose
from retina_gui.core.design.analysis import ObjectSpec, trace_bundle
from retina_gui.core.design.configuration import evaluate, with_focus_shift
from retina_gui.core.design.facility import facility_spots
from retina_gui.core.design.tracer import OpticalSystem
from retina_gui.ui.common.bench_design import bench_config

CENTRE = np.array([959.5, 599.5])
RELAY_PARTS = ("AC508-250-A", "AC508-300-A", "AC508-500-A")  # the surfaces' labels


@pytest.fixture(scope="module")
def screen_h(nominal) -> float:
    """The screen height whose image fills the sensor: the short side less the twin's margin."""
    return filled_height_mm(1200 * 0.0096, nominal.settings["coverage_margin_mm"])


def chief_ray_pixels(system: OpticalSystem, screen_px: np.ndarray, bench) -> np.ndarray:
    """Camera pixels of screen points by the core's coaxial tracer: each point's chief ray traced
    at its radius along y (the system is rotationally symmetric), the exit tangent turned to the
    point's azimuth, the LoS -tangent projected with the camera's intrinsics."""
    local = (screen_px - CENTRE) * 0.0096
    radius = np.hypot(*local.T)
    rays, _ = trace_bundle(
        system, ObjectSpec(tuple(radius), 0.0), np.array([[0.0, 0.0]]), (587.6,), clip=False
    )
    tangent = rays.direction[:, 1] / rays.direction[:, 2]
    unit = local / np.maximum(radius, 1e-12)[:, None]
    los = -tangent[:, None] * unit
    k = bench.camera.intrinsics
    pixels, _ = cv2.projectPoints(
        np.column_stack([los, np.ones(len(los))]), np.zeros(3), np.zeros(3),
        k.camera_matrix, k.dist_coeffs,
    )  # fmt: skip
    return pixels.reshape(-1, 2)


def test_the_nominal_twin_maps_the_screen_as_the_designs_chief_rays(nominal, twin, screen_h):
    rng = np.random.default_rng(11)
    screen = rng.uniform([0, 0], [1919, 1199], (300, 2))
    mapped = truth.screen_to_camera(nominal, screen)
    expected = chief_ray_pixels(twin.focused(screen_h).system, screen, nominal)
    error = np.abs(mapped - expected).max()
    print(f"nominal twin against the core's chief rays: {error:.2e} camera px at most")
    assert error < 0.05  # the bound; the splines hold it to ~1e-4 px
    # and back: the inverse map takes the camera pixel to the screen point
    back = truth.camera_to_screen(nominal, mapped)
    assert np.abs(back - screen).max() < 1e-3


def test_the_twins_stages_start_where_the_lens_panel_puts_them(nominal, twin, screen_h):
    """The panel's targets (paraxial placement, then the traced focus) are the twin's."""
    report = with_focus_shift(
        evaluate(bench_config(nominal)), twin.focused(screen_h).screen_shift_mm
    )
    targets = nominal.settings["paraxial_targets_mm"]
    origin = targets["screen"]
    for role in ("relay", "collimator", "camera"):
        assert targets[role] - origin == pytest.approx(report.stage_targets_mm[role], abs=1e-9)
    for role, stage in nominal.stages.items():
        assert stage.position_mm == pytest.approx(targets.get(role, 0.0), abs=1e-9)


def test_a_relay_move_rescales_and_blurs_as_the_traced_lenses_say(twin, screen_h):
    with closing(load_bench("sim", nominal=True)) as bench:
        edge = np.array([[300.0, 200.0], [1700.0, 1000.0], [959.5, 599.5]])
        start = twin.focused(screen_h)
        before = truth.screen_to_camera(bench, edge)
        bench.stages["relay"].move_by(2.0)
        bench.stages["relay"].wait()
        after = truth.screen_to_camera(bench, edge)
        sigma = truth.spot_sigma_px(bench, edge[2:])[0]
    moved = OpticalSystem(
        tuple(
            replace(s, z_mm=s.z_mm + 2.0) if s.label in RELAY_PARTS else s
            for s in start.system.surfaces
        ),
        start.system.stop,
    )  # fmt: skip
    expected = chief_ray_pixels(moved, edge, bench)
    assert np.abs(after - expected).max() < 0.05
    scale = np.hypot(*(after[0] - after[2])) / np.hypot(*(before[0] - before[2]))
    assert abs(scale - 1) > 0.01  # the magnification changed visibly
    # the screen centre's blur, against the core's pupil-integrated spot at the moved placement
    spot = facility_spots(replace(start, system=moved), (0.0,))
    rms_um = float(spot.polychromatic_rms_um()[0])
    assert sigma * np.sqrt(2) * 3.45 == pytest.approx(rms_um, rel=0.05)
    assert rms_um > 2 * float(facility_spots(start, (0.0,)).polychromatic_rms_um()[0])


def test_mounting_errors_are_drawn_per_element_and_move_the_image(twin, screen_h):
    with closing(load_bench("sim", seed=4)) as bench:
        elements = np.array(truth.hidden_errors(bench)["element_mountings"])[: len(twin.elements)]
    assert len(twin.elements) == 5 and np.all(np.abs(elements[:, :2]) <= 0.1)
    assert np.all(np.abs(elements[:, 2:4]) <= 0.1) and np.all(np.abs(elements[:, 4]) <= 0.1)
    assert len({tuple(row) for row in elements}) == 5  # each lens its own
    positions = twin.nominal_positions_mm(screen_h)
    half = (9.216, 5.76)
    straight = twin.traced_map(TwinPose(positions), half)
    tilted = [Mounting()] * 5
    tilted[3] = Mounting((0.1, 0.0))  # the first collimator lens 0.1 mm off its tube's axis
    moved = twin.traced_map(TwinPose(positions, elements=tuple(tilted)), half)
    shift = moved.los(np.zeros((1, 2))) - straight.los(np.zeros((1, 2)))
    # a 0.1 mm decentre of a lens near the collimator's focus swings the LoS by ~0.1 / f
    assert 1e-4 < np.hypot(*shift[0]) < 5e-3
    assert abs(shift[0, 1]) < 1e-3 * abs(shift[0, 0])  # along the decentre
