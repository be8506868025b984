"""Mutation fuzz of Zemax .zmx lens files: every mutant is refused naming the file, or is a
lens the tracer traces."""

from pathlib import Path

import numpy as np
from fuzzing import assert_held, fuzz_settings, text_mutants
from hypothesis import given

from retina_gui.core.design.prescription import Lens
from retina_gui.core.design.tracer import collimated_stack, launch, trace
from retina_gui.core.design.zemax import read_zmx

EXAMPLES = 300
NAME = "lens.zmx"
VALID_BYTES = (Path(__file__).parent / "fixtures" / "test-doublet.zmx").read_bytes()
MUTANTS = text_mutants(VALID_BYTES)
read = read_zmx


def use(lens: Lens) -> None:
    """Finite geometry, apertures inside their spheres, and a paraxial matrix and an axial
    bundle that trace to finite numbers."""
    for surface in lens.surfaces:
        assert np.isfinite(surface.thickness_mm) and surface.thickness_mm >= 0, surface
        assert 0 < surface.semi_diameter_mm <= abs(surface.radius_mm), surface
    radius = min(s.semi_diameter_mm for s in lens.surfaces)
    system = collimated_stack([lens], [], radius)
    assert np.all(np.isfinite(system.paraxial_matrix(587.6)))
    heights = np.linspace(-radius / 2, radius / 2, 5)
    origins = np.column_stack([heights, 0 * heights, heights * 0 - 1])
    rays = launch(origins, np.tile([0.0, 0.0, 1.0], (5, 1)), np.zeros(5, int))
    traced = trace(system, rays, [587.6])
    assert traced.valid[2] and np.all(np.isfinite(traced.position[traced.valid]))


def test_the_fixture_reads_and_traces(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    lens = read(path)
    assert [s.material for s in lens.surfaces] == ["N-BK7", "SF5", ""]
    use(lens)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_zmx(data):
    assert_held(NAME, data, read, use)
