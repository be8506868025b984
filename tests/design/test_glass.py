"""Glass dispersion: the bundled AGF data against optiland's refractiveindex.info values."""

import json
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.design.glass import find_glass, parse_agf, refractive_index
from retina_gui.core.errors import RetinaError

FIXTURES = Path(__file__).parent / "fixtures"


def test_indices_match_optiland_reference():
    # catalogue editions differ (SF10: 6e-5 between the 2018 AGF and refractiveindex.info)
    reference = json.loads((FIXTURES / "optiland_glass_indices.json").read_text())
    for name, expected in reference["indices"].items():
        ours = refractive_index(name, reference["wavelengths_nm"])
        np.testing.assert_allclose(ours, expected, atol=1e-4, err_msg=name)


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
