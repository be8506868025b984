"""Kill -9 at random points of a calibration and of a campaign, resume, and find on the twin the
results of a run that never stopped, bit for bit."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from retina_gui.core.hil.campaign import read_log
from retina_gui.core.storage.frames import load_frame_tiff

pytestmark = pytest.mark.slow

RETINA = [sys.executable, "-c", "import sys; from retina_gui.cli import main; sys.exit(main())"]
KILLS = 4  # kills per run, at points drawn from a seeded generator
SPEC = """format_version = 1
kind = "stars"
frames = 5
seed = 4
[stars]
n_stars = 80
magnitudes = [2.0, 5.0]
min_separation_px = 20.0
"""


def retina(*args: str) -> subprocess.CompletedProcess:
    result = subprocess.run([*RETINA, *args], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result


def kill_when(args: list[str], done: "callable", deadline_s: float) -> bool:
    """Start `retina args`, SIGKILL it once done() holds or deadline_s passed; False when it
    ended by itself first."""
    process = subprocess.Popen(
        [*RETINA, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    start = time.monotonic()
    while process.poll() is None:
        if done() or time.monotonic() - start > deadline_s:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            return True
        time.sleep(0.005)
    return False


def leftovers(directory: Path) -> list[str]:
    """Temporary files of writes a kill cut short (the next run removes them)."""
    return [p.name for p in directory.iterdir() if ".part" in p.name]


def calibration_result(path: Path) -> dict:
    document = json.loads(path.read_text())
    document["metadata"].pop("time_utc")
    return document


def test_a_calibration_killed_at_random_points_resumes_to_the_uninterrupted_result(tmp_path):
    rng = random.Random(19)
    retina("calibrate", "--out", str(tmp_path / "reference.json"), "--session", str(tmp_path / "a"))
    session, out = tmp_path / "b", tmp_path / "resumed.json"
    args = ["calibrate", "--out", str(out), "--session", str(session)]
    kills = 0
    for _ in range(KILLS):
        target = rng.randint(1, 3)  # captures kept before the kill, or a kill at a random time

        def captured(target=target) -> bool:
            return session.is_dir() and len(list(session.glob("calibration-*.npz"))) >= target

        kills += kill_when(args, captured, deadline_s=rng.uniform(1.0, 4.0))
        assert not out.exists()
    assert kills >= 2
    retina(*args)
    assert leftovers(session) == [] and leftovers(tmp_path) == []
    assert calibration_result(out) == calibration_result(tmp_path / "reference.json")


def test_a_campaign_killed_at_random_points_resumes_to_the_uninterrupted_frames(tmp_path):
    rng = random.Random(20)
    spec = tmp_path / "stars.toml"
    spec.write_text(SPEC)
    calibration = tmp_path / "calibration.json"
    retina("calibrate", "--out", str(calibration), "--session", str(tmp_path / "session"))
    common = ["campaign", "--calibration", str(calibration), "--spec", str(spec)]
    retina(*common, "--out", str(tmp_path / "reference"))
    out = tmp_path / "resumed"
    kills = 0
    for _ in range(KILLS):
        target = rng.randint(1, 4)

        def logged(target=target) -> bool:
            log = out / "frames.jsonl"
            return log.exists() and log.read_bytes().count(b"\n") >= target

        kills += kill_when([*common, "--out", str(out)], logged, rng.uniform(1.0, 4.0))
    assert kills >= 2
    retina(*common, "--out", str(out))
    assert leftovers(out) == []

    reference, _ = read_log(tmp_path / "reference")
    resumed, redone = read_log(out)
    assert redone == [] and sorted(resumed) == sorted(reference) == list(range(5))
    for k in range(5):
        kept = {"timestamp", "files"}  # when the frame was taken differs, and so its TIFF header
        assert {key: v for key, v in resumed[k].items() if key not in kept} == {
            key: v for key, v in reference[k].items() if key not in kept
        }
        mine, _ = load_frame_tiff(out / resumed[k]["camera_frame"])
        theirs, _ = load_frame_tiff(tmp_path / "reference" / reference[k]["camera_frame"])
        assert np.array_equal(mine, theirs)
        shown = (out / resumed[k]["display_frame"]).read_bytes()
        assert shown == (tmp_path / "reference" / reference[k]["display_frame"]).read_bytes()
