"""Glass dispersion: the bundled AGF data against optiland's refractiveindex.info values."""

import json
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.design.glass import (
    find_glass,
    load_glass_catalog,
    parse_agf,
    refractive_index,
)
from retina_gui.core.errors import RetinaError

FIXTURES = Path(__file__).parent / "fixtures"


REFERENCE = json.loads((FIXTURES / "optiland_glass_indices.json").read_text())
# the AGF data and refractiveindex.info agree to 2e-16 but for H-K9L (9e-6: catalogue editions);
# a lead glass and its N- twin differ by 1.9e-5 (BAF10) to 6e-5 (SF10, SF11)
INDEX_TOLERANCE = 1e-5


def test_indices_match_optiland_reference():
    for name, expected in REFERENCE["indices"].items():
        ours = refractive_index(name, REFERENCE["wavelengths_nm"])
        np.testing.assert_allclose(ours, expected, rtol=0, atol=INDEX_TOLERANCE, err_msg=name)


def test_reference_tells_each_lead_glass_from_its_twin():
    indices = REFERENCE["indices"]
    pairs = [("SF5", "N-SF5"), ("SF10", "N-SF10"), ("SF11", "N-SF11"), ("HIKARI:BAF10", "N-BAF10")]
    for lead, lead_free in pairs:
        assert REFERENCE["files"][lead].endswith(f"/{lead.rpartition(':')[2]}.yml")
        assert np.abs(np.subtract(indices[lead], indices[lead_free])).max() > INDEX_TOLERANCE


def test_lead_glass_and_its_n_twin_never_resolve_to_each_other():
    schott = load_glass_catalog()["SCHOTT"]
    pairs = [(name, f"N-{name}") for name in schott if f"N-{name}" in schott]
    assert {"SF5", "SF11", "SF10", "LAK21"} <= {lead for lead, _ in pairs}
    for lead, lead_free in pairs:
        assert (find_glass(lead).name, find_glass(lead_free).name) == (lead, lead_free)
    assert find_glass("BAF10").vendor == "HIKARI"  # Hikari's lead BAF10: SCHOTT has only N-BAF10
    assert find_glass("N-BAF10").vendor == "SCHOTT"
    with pytest.raises(RetinaError, match="SCHOTT:N-LAK22 is another glass, not a spelling"):
        find_glass("LAK22")
    with pytest.raises(
        RetinaError, match="unknown glass 'SCHOTT:BAF10'.*SCHOTT:N-BAF10 is another"
    ):
        find_glass("SCHOTT:BAF10")


def test_names_match_whole_and_in_any_case():
    assert find_glass("n-sf57htultra").name == "N-SF57HTultra"
    assert find_glass("SUMITA:K-BAF8").name == "K-BaF8"
    assert find_glass("sf5").name == "SF5"


def test_catalogue_nd_matches_vendor_nd():
    for name in ("N-BK7", "N-SF11", "E-BAF11", "S-LAH64", "H-K9L", "N-BAF10"):
        glass = find_glass(name)
        assert glass.index(587.56) == pytest.approx(glass.nd, abs=2e-5)


def test_vendor_prefix_and_air():
    assert find_glass("OHARA:S-LAH64").vendor == "OHARA"
    np.testing.assert_array_equal(refractive_index("", [500.0, 600.0]), [1.0, 1.0])


def test_unknown_glass_is_an_error_not_air():
    with pytest.raises(RetinaError, match="unknown glass 'N-BK77'"):
        refractive_index("N-BK77", 587.6)


def test_wavelength_outside_catalogue_range():
    with pytest.raises(RetinaError, match="catalogued for"):
        find_glass("N-BK7").index(5000.0)


def test_agf_parsing_and_errors():
    text = "CC test\nNM TESTGLASS 2 0 1.5 60 0 0\nCD 1.0 0.01 0 0 0 0\nLD 0.3 2.5\n"
    glass = parse_agf(text, "TEST", "test.agf")["TESTGLASS"]
    # Sellmeier with one term K=1, L=0.01: n^2 = 1 + l^2 / (l^2 - 0.01)
    lam = 0.5876
    assert glass.index(587.6) == pytest.approx(np.sqrt(1 + lam**2 / (lam**2 - 0.01)), rel=1e-12)
    with pytest.raises(
        RetinaError, match=r"test.agf, line 1: glass BAD uses dispersion formula 42"
    ):
        parse_agf("NM BAD 42 0 1.5 60\n", "TEST", "test.agf")
    with pytest.raises(RetinaError, match=r"test.agf, line 3: malformed CD"):
        parse_agf("CC\nNM G 2 0 1.5 60\nCD 1.0 x\n", "TEST", "test.agf")
