"""Mutation fuzz of a calibration session's manifest (session.json, an internal file): resuming
reads it for the exposure and compares it with the acquisition; every mutant is refused naming
the file or the session, or gives a finite positive exposure."""

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from fuzzing import PROJECT_ERRORS, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from retina_gui.core.calibration.acquisition import (
    MANIFEST,
    DisplayJob,
    _check_manifest,
    session_exposure,
)

EXAMPLES = 300
JOBS = [DisplayJob("job-0", np.zeros((12, 16), np.uint8))]
SETTINGS = {"profile": "sim", "seed": 1, "exposure_us": 8000.0}
VALID = {
    "format_version": 1,
    "jobs": {job.name: job.digest() for job in JOBS},
    "settings": SETTINGS,
}
VALID_BYTES = json.dumps(VALID, indent=1).encode()
MUTANTS = st.one_of(
    text_mutants(VALID_BYTES), tree_mutants(VALID, lambda tree: json.dumps(tree).encode())
)


class Camera:
    exposure_us = None

    def set_exposure(self, exposure_us: float) -> None:
        self.exposure_us = exposure_us


class Bench:
    camera = Camera()


def outcome(data: bytes) -> str:
    with tempfile.TemporaryDirectory() as directory:
        session = Path(directory)
        (session / MANIFEST).write_bytes(data)
        (session / "job-0.npz").write_bytes(b"a capture")  # a session being resumed
        try:
            exposure = session_exposure(Bench(), JOBS[0].frame, session)
        except PROJECT_ERRORS as error:
            return "error" if str(session) in str(error) else f"unnamed: {error}"
        if not (math.isfinite(exposure) and exposure > 0):
            return f"insane: exposure {exposure}"
        try:
            _check_manifest(session, JOBS, SETTINGS | {"exposure_us": exposure})
        except PROJECT_ERRORS as error:
            return "error" if str(session) in str(error) else f"unnamed: {error}"
    return "accepted"


def test_a_valid_manifest_resumes_at_its_exposure():
    assert outcome(VALID_BYTES) == "accepted"


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_session_manifest(data):
    assert outcome(data) in ("error", "accepted")
