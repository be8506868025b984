"""Mutation fuzz of a sky campaign's directory (its internal files: campaign.json, frames.jsonl):
every mutant is refused naming the file, or read to frames and a summary that are sane; a damaged
log line only sends its frame back to be acquired again."""

import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fuzzing import PROJECT_ERRORS, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from hardware.profile import load_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.hil.campaign import campaign_spec_from_dict, load_campaign_spec, read_log
from retina_gui.core.hil.campaign.directory import LOG, MANIFEST, read_manifest, spec_refusal
from retina_gui.core.hil.campaign.run import run_campaign, summarise

EXAMPLES = 200
SKY_TWO_FRAMES = load_campaign_spec("resources/campaigns/sky.toml").to_dict() | {"frames": 2}
pytestmark = pytest.mark.slow


def _campaign() -> Path:
    """A 2-frame sky campaign on the twin, made once."""
    directory = Path(tempfile.mkdtemp(prefix="fuzz-campaign-"))
    bench = load_bench("sim", seed=1)
    try:
        calibration = calibrate_bench(bench, "sim").calibration
        calibration.save(directory / "calibration.json")
        spec = campaign_spec_from_dict(SKY_TWO_FRAMES)
        run_campaign(bench, calibration, spec, directory / "run", health_ratio=None)
    finally:
        bench.close()
    return directory


ORIGIN = _campaign()
RUN = ORIGIN / "run"
LOG_BYTES = (RUN / LOG).read_bytes()
MANIFEST_BYTES = (RUN / MANIFEST).read_bytes()
SKY = campaign_spec_from_dict(
    load_campaign_spec("resources/campaigns/sky.toml").to_dict() | {"frames": 2}
)
LINES = [json.loads(line) for line in LOG_BYTES.splitlines()]


def dump_lines(entries) -> bytes:
    return b"".join(json.dumps(e).encode() + b"\n" for e in entries)


LOG_MUTANTS = st.one_of(text_mutants(LOG_BYTES), tree_mutants(LINES, dump_lines))
MANIFEST_MUTANTS = st.one_of(
    text_mutants(MANIFEST_BYTES),
    tree_mutants(json.loads(MANIFEST_BYTES), lambda tree: json.dumps(tree).encode()),
)


def outcome(log: bytes, manifest: bytes) -> str:
    with tempfile.TemporaryDirectory() as directory:
        out = Path(directory) / "run"
        shutil.copytree(RUN, out)
        (out / LOG).write_bytes(log)
        (out / MANIFEST).write_bytes(manifest)
        try:
            found = read_manifest(out)
            entries, redo = read_log(out)
        except PROJECT_ERRORS as error:
            return "error" if str(out) in str(error) else f"unnamed: {error}"
        assert set(entries) <= {0, 1}
        if found is None:
            return "accepted"
        # what the runner does with them: compare the recorded spec, sum the frames up
        refusal = spec_refusal(found.spec, SKY, out)
        assert refusal is None or str(out) in refusal
        summary = summarise(SKY, out, found.exposure_us, entries)
        assert summary.frames == len(entries) and found.exposure_us > 0
        for block in (summary.errors_arcsec, summary.errors_px):
            assert block is None or all(math.isfinite(v) and v >= 0 for v in block.values())
        attitude = summary.attitude
        if attitude is not None and attitude["cross_boresight_arcsec"] is not None:
            assert all(np.isfinite(list(attitude["cross_boresight_arcsec"].values())))
        assert all(isinstance(line, str) for line in redo)
        return "accepted"


def test_the_valid_directory_reads_back_as_written():
    assert outcome(LOG_BYTES, MANIFEST_BYTES) == "accepted"
    entries, redo = read_log(RUN)
    assert sorted(entries) == [0, 1] and redo == []


@fuzz_settings(EXAMPLES)
@given(LOG_MUTANTS)
def test_fuzz_campaign_log(log):
    assert outcome(log, MANIFEST_BYTES) in ("error", "accepted")


@fuzz_settings(EXAMPLES)
@given(MANIFEST_MUTANTS)
def test_fuzz_campaign_manifest(manifest):
    assert outcome(LOG_BYTES, manifest) in ("error", "accepted")
