"""Mutation fuzz of bench profile TOML files: every mutant is refused naming the file, or opens
a bench (the simulated one) with sane optics."""

import math

import tomllib
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st
from toml_writer import toml_bytes

from hardware.config import RESOURCES
from hardware.profile import load_bench

EXAMPLES = 120  # each accepted mutant opens a simulated bench
NAME = "bench.toml"
VALID_BYTES = (RESOURCES / "benches" / "sim.toml").read_bytes()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(tomllib.loads(VALID_BYTES.decode()), toml_bytes)
)


def read(path):
    return load_bench(str(path))


def use(bench) -> None:
    try:
        optics = bench.optics
        assert math.isfinite(optics.design_fov_deg) and 0 < optics.design_fov_deg < 90
        assert optics.collimator.focal_mm > 0 and math.isfinite(optics.collimator.focal_mm)
        frame = bench.camera.grab()
        assert frame.data.ndim == 2 and frame.data.dtype.kind == "u"
    finally:
        bench.close()


def test_the_shipped_profile_opens(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    use(read(path))


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_bench_profile(data):
    assert_held(NAME, data, read, use)
