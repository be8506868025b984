"""Mutation fuzz of lens catalogue JSON files: every mutant is refused naming the file, or each
of its lenses traces and has a finite nominal focal length."""

import json
import math

from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_zmx import use as use_lens

from retina_gui.core.design.catalog import bundled_catalog, lens_to_entry, read_catalog_json

EXAMPLES = 300
NAME = "lenses.json"
PARTS = ("AC254-075-A", "LA1050-A")
VALID = {
    "format_version": 1,
    "source": "fixture",
    "lenses": {
        part: lens_to_entry(bundled_catalog().get(part), bundled_catalog().nominal_efl_mm[part])
        for part in PARTS
    },
}
VALID_BYTES = json.dumps(VALID, indent=1).encode()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(VALID, lambda tree: json.dumps(tree).encode())
)
read = read_catalog_json


def use(catalog) -> None:
    for part, lens in catalog.lenses.items():
        efl = catalog.nominal_efl_mm[part]
        assert math.isfinite(efl) and efl != 0, (part, efl)
        use_lens(lens)
        use_lens(catalog.get(f"{part}:R"))


def test_a_valid_catalogue_reads_back_identically(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    catalog = read(path)
    for part in PARTS:
        assert catalog.get(part) == bundled_catalog().get(part)
    use(catalog)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_lens_catalogue(data):
    assert_held(NAME, data, read, use)
