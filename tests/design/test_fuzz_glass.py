"""Mutation fuzz of the glass catalogue JSON: every mutant is refused naming the file or sane."""

import json
import warnings

import numpy as np
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.design.glass import glasses_to_json, load_glass_catalog

EXAMPLES = 300
CATALOG = load_glass_catalog()
VALID = glasses_to_json(
    [CATALOG["SCHOTT"]["N-BK7"], CATALOG["SCHOTT"]["N-SF6"], CATALOG["OHARA"]["S-LAH79"]],
    {"SCHOTT": "fixture", "OHARA": "fixture"},
)
VALID_BYTES = json.dumps(VALID, indent=1).encode()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(VALID, lambda tree: json.dumps(tree).encode())
)
NAME = "glasses.json"
read = load_glass_catalog.__wrapped__


def use(catalog) -> None:
    """Every glass gives a finite index between 1 and 5 across its catalogued range."""
    for vendor, glasses in catalog.items():
        for name, glass in glasses.items():
            low, high = glass.min_wavelength_nm, glass.max_wavelength_nm
            assert 0 < low < high, f"{vendor}:{name} range {low}-{high} nm"
            assert 1 <= glass.nd < 5 and glass.vd > 0, f"{vendor}:{name} nd {glass.nd}"
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                index = glass.index(np.linspace(low, high, 7))
            assert np.all(np.isfinite(index)) and np.all((index >= 1) & (index < 5)), index


def test_a_valid_catalogue_reads_back_identically(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    catalog = read(path)
    assert catalog["SCHOTT"]["N-BK7"] == CATALOG["SCHOTT"]["N-BK7"]
    use(catalog)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_glass_catalogue(data):
    assert_held(NAME, data, read, use)
