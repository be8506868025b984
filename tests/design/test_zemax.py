"""Zemax .zmx and .zmf readers and the bundled lens catalogue."""

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.design.analysis import effective_focal_mm
from retina_gui.core.design.catalog import lens_to_entry, load_catalog, read_lens_files
from retina_gui.core.design.tracer import collimated_stack
from retina_gui.core.design.zemax import ZMF_HEADER, parse_zmx, read_zmf, read_zmx, zmf_key
from retina_gui.core.errors import RetinaError

ZMX = (Path(__file__).parent / "fixtures" / "test-doublet.zmx").read_text()


def test_zmx_surfaces():
    lens = parse_zmx(ZMX, "test.zmx")
    assert lens.part == "TEST-DOUBLET"
    assert [s.material for s in lens.surfaces] == ["N-BK7", "SF5", ""]
    assert lens.surfaces[0].radius_mm == pytest.approx(1 / 0.0214868)
    assert lens.surfaces[1].thickness_mm == 2.5 and lens.surfaces[2].thickness_mm == 0.0
    assert lens.diameter_mm == pytest.approx(25.4)
    assert lens.glass_vendors == ("SCHOTT",)


def test_zmx_file_utf16(tmp_path):
    path = tmp_path / "lens.zmx"
    path.write_bytes(ZMX.encode("utf-16"))
    assert read_zmx(path).surfaces[1].material == "SF5"
    catalog = read_lens_files([path])
    assert catalog.get("TEST-DOUBLET:R").surfaces[0].material == "SF5"


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        (ZMX.replace("DISZ 2.5", "DISZ two"), r"bad.zmx, line 16: DISZ value 'two'"),
        (ZMX.replace("  TYPE", "").replace("SURF 2\n", "SURF 2\n  TYPE EVENASPH\n"), "line 15"),
        (ZMX.replace("GLAS N-BK7 0 0 1.5168 64.17", "GLAS MIRROR"), "mirrors"),
        ("VERS 1\nSURF 0\n  DISZ 1\n", "no surface is followed by glass"),
    ],
)
def test_zmx_errors_name_file_and_line(broken, message):
    with pytest.raises(RetinaError, match=message):
        parse_zmx(broken, "bad.zmx")


def _zmf_bytes(records):
    out = struct.pack("<I", 1001)
    for name, text, efl, epd in records:
        raw = np.frombuffer(text.encode("latin-1"), np.uint8)
        coded = (raw ^ zmf_key(len(raw), efl, epd)).tobytes()
        out += ZMF_HEADER.pack(name.encode(), 1, 2, 0, 0, 0, 0, len(coded), efl, epd) + coded
    return out


def test_zmf_round_trip_and_truncation(tmp_path):
    path = tmp_path / "cat.zmf"
    data = _zmf_bytes([("TEST-DOUBLET", ZMX, 100.0, 25.4), ("OTHER", ZMX, 74.9, 45.72)])
    path.write_bytes(data)
    lenses = read_zmf(path)
    assert set(lenses) == {"TEST-DOUBLET", "OTHER"}
    assert lenses["OTHER"].surfaces[2].radius_mm == pytest.approx(1 / -0.0104668)
    with pytest.raises(RetinaError, match="no lens named NOPE"):
        read_zmf(path, ["NOPE"])
    path.write_bytes(data[:-10])
    with pytest.raises(RetinaError, match="runs past the end"):
        read_zmf(path)
    path.write_bytes(b"\x00\x01\x02\x03")
    with pytest.raises(RetinaError, match="not a Zemax .zmf"):
        read_zmf(path)


def test_zmf_key_matches_string_formatting():
    # the key is digits 4-6 of '%.8e' of k_i; check the vectorised digits against Python's format
    efl, epd = 74.9, 45.72
    v = math.cos(6 * efl + 3 * epd)
    v = math.cos(655 * math.pi / 180 * v) + v
    i = np.arange(3000)
    k = 13.2 * (v + np.sin(17 * (i + 3))) * (i + 1)
    expected = np.array([int(f"{x:.8e}"[4:7]) for x in k]) % 256
    np.testing.assert_array_equal(zmf_key(3000, efl, epd), expected)


def test_catalogue_covers_thorlabs_families_with_provenance():
    catalog = load_catalog()
    for prefix in ("AC254-", "AC508-", "LA1", "LB1"):
        assert len(catalog.parts(prefix)) >= 8, prefix
    for part in catalog.parts():
        assert catalog.lenses[part].provenance.startswith("Thorlabs catalogue, via")


def test_catalogue_focal_lengths_match_vendor_nominal():
    catalog = load_catalog()
    for part in catalog.parts():
        lens = catalog.get(part)
        efl = effective_focal_mm(collimated_stack([lens], [], 5.0))
        assert efl == pytest.approx(catalog.nominal_efl_mm[part], rel=0.01), part


def test_unknown_part_suggests_close_names():
    with pytest.raises(RetinaError, match="did you mean AC508-075-A"):
        load_catalog().get("AC508-075")


def test_catalogue_parts_sort_their_numbers_numerically():
    parts = load_catalog().parts("AC508")
    assert parts.index("AC508-500-A") < parts.index("AC508-750-A") < parts.index("AC508-1000-A")
    assert parts[0] == "AC508-075-A"


def test_a_catalogue_entry_may_give_the_vendors_clear_aperture(tmp_path):
    entry = lens_to_entry(load_catalog().get("AC254-100-A"), 100.0)
    assert "clear_aperture_mm" not in entry  # Thorlabs' data: 90 % of the diameter
    path = tmp_path / "mine.json"
    for clear, found in ((21.0, 21.0), (None, 0.9 * 25.4)):
        given = {**entry, "clear_aperture_mm": clear} if clear else entry
        path.write_text(json.dumps({"format_version": 1, "lenses": {"MINE": given}}))
        assert read_lens_files([path]).get("MINE").clear_diameter_mm == pytest.approx(found)
    path.write_text(
        json.dumps({"format_version": 1, "lenses": {"MINE": {**entry, "clear_aperture_mm": 30.0}}})
    )
    with pytest.raises(RetinaError, match="at most the diameter 25.4 mm"):
        read_lens_files([path])
