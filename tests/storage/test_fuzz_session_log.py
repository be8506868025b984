"""Mutation fuzz of session logs (JSON Lines): every mutant is refused naming the file, or reads
as a header and time-stamped, named events."""

import json
import math
import tempfile
from pathlib import Path

from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.storage.session_log import SessionLog, read_session_log

EXAMPLES = 300
NAME = "session.jsonl"


def valid_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as directory:
        log = SessionLog.create(Path(directory), bench="sim", seed=1)
        log.record("stage_set", stage="relay", target_mm=234.6, position_mm=234.5)
        log.record("calibrated", rms_px=0.012, frames=[1, 2, 3])
        log.close()
        return log.path.read_bytes()


VALID_BYTES = valid_bytes()
LINES = [json.loads(line) for line in VALID_BYTES.splitlines()]
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES),
    tree_mutants(LINES, lambda lines: "".join(json.dumps(e) + "\n" for e in lines).encode()),
)
read = read_session_log


def use(log) -> None:
    header, events = log
    assert isinstance(header, dict) and math.isfinite(header["started"])
    for event in events:
        assert isinstance(event["event"], str) and event["event"], event
        assert math.isfinite(event["t"]) and event["t"] >= 0, event


def test_a_log_reads_back_identically(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    header, events = read(path)
    assert header == LINES[0] and events == LINES[1:]


def test_an_event_cut_short_by_a_crash_is_dropped(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES[:-5])
    header, events = read(path)
    assert header == LINES[0] and events == LINES[1:-1]


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_session_log(data):
    assert_held(NAME, data, read, use)
