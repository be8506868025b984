"""Mutation fuzz of Zemax .zmf lens catalogues: every mutant is refused naming the file, or its
lenses trace."""

import struct
from pathlib import Path

import numpy as np
from fuzzing import WEIRD_NUMBERS, assert_held, byte_mutants, fuzz_settings, text_mutants
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_zmx import use as use_lens

from retina_gui.core.design.zemax import ZMF_HEADER, read_zmf, zmf_key

EXAMPLES = 300
NAME = "catalogue.zmf"
ZMX = (Path(__file__).parent / "fixtures" / "test-doublet.zmx").read_bytes()


def zmf_bytes(records: list[tuple[str, bytes, float, float]], size_change: int = 0) -> bytes:
    out = struct.pack("<I", 1001)
    for name, text, efl, epd in records:
        with np.errstate(all="ignore"):
            key = zmf_key(len(text), efl, epd) if abs(efl) + abs(epd) < 1e300 else 0
        coded = (np.frombuffer(text, np.uint8) ^ key).astype(np.uint8).tobytes()
        size = max(len(coded) + size_change, 0)
        out += ZMF_HEADER.pack(name.encode(), 1, 2, 0, 0, 0, 0, size, efl, epd) + coded
    return out


VALID_BYTES = zmf_bytes([("DOUBLET-A", ZMX, 100.0, 25.4), ("DOUBLET-B", ZMX, 74.9, 45.72)])
numbers = st.sampled_from([float(n) for n in WEIRD_NUMBERS if n[:1] not in "[9"] + [100.0])
MUTANTS = st.one_of(
    byte_mutants(VALID_BYTES),
    text_mutants(ZMX).map(lambda text: zmf_bytes([("A", text, 100.0, 25.4), ("B", ZMX, 1, 2)])),
    st.tuples(numbers, numbers, st.sampled_from([0, 0, -1, 1, 10**6])).map(
        lambda h: zmf_bytes([("A", ZMX, h[0], h[1])], h[2])
    ),
)


def read(path):
    return read_zmf(path)


def use(lenses) -> None:
    assert lenses, "a catalogue read without error holds a lens"
    for lens in lenses.values():
        use_lens(lens)


def test_the_fixture_catalogue_reads_and_traces(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    lenses = read(path)
    assert set(lenses) == {"DOUBLET-A", "DOUBLET-B"}
    use(lenses)


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_zmf(data):
    assert_held(NAME, data, read, use)
