"""The user's attitude algorithm under test, scored against a sky campaign's truth (section 6.1).

Offline: a CSV the algorithm wrote, one line per frame, either `frame,q_x,q_y,q_z,q_w` (ICRS ->
camera, scalar last, as scipy's Rotation.from_quat reads it) or `frame,solved` with solved = 0 for
a frame it could not solve; frames it does not list count as unsolved. Online: a command run on
each frame as it is acquired, `{frame}` replaced by the camera frame TIFF's path, printing one JSON
line on stdout: {"q": [x, y, z, w]} or {"solved": false}. A command that fails, hangs past its
timeout or prints something else is reported for that frame, and the campaign goes on.
"""

from __future__ import annotations

import csv
import json
import math
import shlex
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.directory import parse_log
from retina_gui.core.hil.sky import FrameScore, attitude_summary, frame_score

UNIT_TOLERANCE = 1e-3  # |q| may differ from 1 by this much (then it is normalised)
ALGORITHM_TIMEOUT_S = 30.0
QUATERNION = ("q_x", "q_y", "q_z", "q_w")


def quaternion(values: Any, where: str) -> Rotation:
    """A rotation from a scalar-last quaternion; RetinaError naming `where` when it is not one."""
    try:
        q = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise RetinaError(
            f"{where}: a quaternion is 4 numbers [x, y, z, w], got {values!r}"
        ) from None
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise RetinaError(f"{where}: a quaternion is 4 finite numbers [x, y, z, w], got {values!r}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise RetinaError(f"{where}: the quaternion's norm is {norm:.6g}, not 1; normalise it")
    return Rotation.from_quat(q / norm)


def read_results(path: str | Path) -> dict[int, Rotation | None]:
    """The attitude the algorithm found for each frame it lists (None: not solved)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RetinaError(f"{path} cannot be read as a UTF-8 CSV file ({error})") from None
    rows = list(csv.reader(text.splitlines()))
    header = [cell.strip() for cell in rows[0]] if rows else []
    has_q = set(QUATERNION) <= set(header)
    if (
        header[:1] != ["frame"]
        or not (has_q or "solved" in header)
        or len(set(header)) < len(header)
    ):
        raise RetinaError(
            f"{path}: the header must be 'frame,q_x,q_y,q_z,q_w' (an unsolved frame: its "
            "quaternion left empty, or a 'solved' column at 0) or 'frame,solved'"
        )
    column = {name: i for i, name in enumerate(header)}
    results: dict[int, Rotation | None] = {}
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        where = f"{path}, line {line}"
        if len(row) != len(header):
            raise RetinaError(f"{where}: {len(row)} columns, the header has {len(header)}")
        cells = {name: row[i].strip() for name, i in column.items()}
        try:
            frame = int(cells["frame"])
        except ValueError:
            raise RetinaError(
                f"{where}: frame must be an integer, got {cells['frame']!r}"
            ) from None
        if frame < 0 or frame in results:
            raise RetinaError(f"{where}: frame {frame} is negative or listed twice")
        solved = cells.get("solved", "1")
        if solved not in ("0", "1"):
            raise RetinaError(f"{where}: solved must be 0 or 1, got {solved!r}")
        if solved == "0" or not has_q or not cells["q_x"]:
            results[frame] = None
            continue
        values = [cells[key] for key in QUATERNION]
        try:
            numbers = [float(value) for value in values]
        except ValueError:
            raise RetinaError(f"{where}: the quaternion must be numbers, got {values}") from None
        results[frame] = quaternion(numbers, where)
    return results


def logged_truth(out: str | Path) -> dict[int, Rotation]:
    """Each logged frame's true attitude (ICRS -> camera) of the sky campaign in `out`."""
    entries, _ = parse_log(Path(out))
    truth = {}
    for index, entry in entries.items():
        if "attitude_icrs_to_camera_quat" not in entry:
            raise RetinaError(f"{out} is not a sky campaign: frame {index} has no attitude truth")
        truth[index] = quaternion(entry["attitude_icrs_to_camera_quat"], f"{out}, frame {index}")
    if not truth:
        raise RetinaError(f"{out} holds no logged frame; run the campaign first")
    return truth


def score_results(out: str | Path, results: str | Path) -> dict[str, Any]:
    """The scores of the results file against the campaign's truth, frame by frame and summed up
    as the campaign summary's `attitude`; frames the results do not list count as unsolved."""
    truth, found = logged_truth(out), read_results(results)
    unknown = sorted(set(found) - set(truth))
    if unknown:
        raise RetinaError(
            f"{results} lists frames the campaign in {out} did not log: {unknown[:5]}; score "
            "the results of this campaign"
        )
    scores = {k: frame_score(truth[k], found.get(k)) for k in sorted(truth)}
    return {
        "attitude": attitude_summary(list(scores.values())),
        "per_frame": [{"frame": k, **score.as_dict()} for k, score in scores.items()],
        "unlisted_frames": sorted(set(truth) - set(found)),
    }


def run_algorithm(
    command: str, frame_path: Path, truth: Rotation, timeout_s: float = ALGORITHM_TIMEOUT_S
) -> dict[str, Any]:
    """Run the user's command on one frame and score what it prints; a failure is the frame's
    `error`, never the campaign's."""
    argv = shlex.split(command.replace("{frame}", shlex.quote(str(frame_path))))
    try:
        done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return _failed(f"no answer within {timeout_s:g} s (timed out)")
    except OSError as error:
        return _failed(f"could not run {argv[0]!r}: {error.strerror}")
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or [""]
        return _failed(f"exited with status {done.returncode}: {tail[0][:200]}")
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    try:
        answer = json.loads(lines[-1]) if lines else None
        if not isinstance(answer, dict):
            raise ValueError
        if answer.get("solved") is False:
            return {"error": None} | FrameScore(False).as_dict()
        estimate = quaternion(answer.get("q"), "the algorithm's answer")
    except (ValueError, RetinaError) as error:
        reason = str(error) if isinstance(error, RetinaError) else "not one JSON object"
        return _failed(f'printed no {{"q": [x, y, z, w]}} or {{"solved": false}} line ({reason})')
    score = frame_score(truth, estimate)
    return {"error": None, "q": estimate.as_quat().tolist()} | score.as_dict()


def _failed(reason: str) -> dict[str, Any]:
    return {"error": reason} | FrameScore(False).as_dict()


def logged_algorithm_scores(entries: list[dict]) -> list[FrameScore]:
    """The algorithm's scores logged with the frames (a failed run: unsolved)."""
    scores = []
    for entry in entries:
        result = entry.get("algorithm") or {}
        if result.get("solved"):
            errors = (result[k] for k in ("cross_boresight_arcsec", "about_boresight_arcsec"))
            scores.append(FrameScore(True, *errors, result.get("ape_arcsec", math.nan)))
        else:
            scores.append(FrameScore(False))
    return scores
