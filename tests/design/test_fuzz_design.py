"""Mutation fuzz of facility design TOML files: every mutant is refused naming the file, or is a
design of known-form parts and sane lengths that builds or is refused as a facility."""

import contextlib
import math
import tempfile
from pathlib import Path

import tomllib
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st
from toml_writer import toml_bytes

from retina_gui.core.design.facility import (
    DESIGN_DIR,
    FacilityDesign,
    build_facility,
    design_to_toml,
    load_design,
)
from retina_gui.core.errors import RetinaError

EXAMPLES = 300
NAME = "design.toml"
VALID_BYTES = (DESIGN_DIR / "retina-final.toml").read_bytes()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(tomllib.loads(VALID_BYTES.decode()), toml_bytes)
)
read = load_design


def use(design: FacilityDesign) -> None:
    """Lengths positive and finite, parts non-empty, then the facility is built (or refused as
    one: a design can be sound and still not serve a 25 mm objective)."""
    for value in (design.sensor_height_mm, design.screen_height_mm):
        assert math.isfinite(value) and value > 0, value
    for group in (design.relay, design.collimator):
        assert group.parts and all(isinstance(p, str) and p.strip() for p in group.parts)
        assert all(math.isfinite(g) and g >= 0 for g in group.gaps_mm), group.gaps_mm
    assert load_design_text(design_to_toml(design)).relay == design.relay  # saved, read again
    with contextlib.suppress(RetinaError):
        build_facility(design, 25.0, 2.8)


def load_design_text(text: str) -> FacilityDesign:
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / NAME
        path.write_text(text)
        return load_design(path)


def test_the_bundled_design_reads_and_builds(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    design = read(path)
    assert design.relay.parts[0] == "AC508-250-A:R"
    use(design)
    assert build_facility(design, 25.0, 2.8).system.surfaces


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_design(data):
    assert_held(NAME, data, read, use)
