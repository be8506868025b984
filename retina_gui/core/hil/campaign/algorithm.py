"""The user's algorithm under test, scored against a campaign's truth (section 6): attitudes on
sky campaigns, the limb (an ellipse, or the limb points it found) on Moon campaigns.

Offline: a CSV the algorithm wrote, one line per frame: `frame,q_x,q_y,q_z,q_w` (ICRS -> camera,
scalar last, as scipy's Rotation.from_quat reads it) for sky campaigns,
`frame,centre_x,centre_y,major,minor,angle_deg` (the limb ellipse in camera px: semi-axes, the
major axis' angle from +x towards +y) for Moon ones, or `frame,x,y`, one line per limb point (camera
px); a frame not solved has its values left empty (or a `solved` column at 0), and frames it does
not list count as unsolved. Online: a command run on each frame as it is acquired, `{frame}`
replaced by the camera frame TIFF's path, printing one JSON line on stdout: {"q": [x, y, z, w]},
{"ellipse": [cx, cy, major, minor, angle_deg]}, {"limb_points": [[x, y], ...]} or
{"solved": false}. A command that fails, hangs past its timeout or prints something else is
reported for that frame, and the campaign goes on. Limb points are scored by the ellipse fitted
to them (as an ellipse is) and by their distances to the intended limb.
"""

from __future__ import annotations

import csv
import json
import shlex
import subprocess
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from retina_gui.core.calibration.statistics import summary
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.directory import parse_log
from retina_gui.core.hil.scenes import Ellipse
from retina_gui.core.hil.sky import FrameScore, attitude_summary, frame_score

UNIT_TOLERANCE = 1e-3  # |q| may differ from 1 by this much (then it is normalised)
ALGORITHM_TIMEOUT_S = 30.0
QUATERNION = ("q_x", "q_y", "q_z", "q_w")
ELLIPSE = ("centre_x", "centre_y", "major", "minor", "angle_deg")
POINT = ("x", "y")
MIN_LIMB_POINTS = 5  # an ellipse has five parameters
Found = Rotation | Ellipse | NDArray | None  # what the algorithm found on one frame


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


def read_results(path: str | Path) -> dict[int, Found]:
    """What the algorithm found for each frame it lists: an attitude (sky), a limb ellipse or
    its limb points (Moon), None when it did not solve the frame."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RetinaError(f"{path} cannot be read as a UTF-8 CSV file ({error})") from None
    rows = list(csv.reader(text.splitlines()))
    header = [cell.strip() for cell in rows[0]] if rows else []
    formats = (QUATERNION, ELLIPSE, POINT)
    values = next((names for names in formats if set(names) <= set(header)), ())
    if (
        header[:1] != ["frame"]
        or not (values or "solved" in header)
        or len(set(header)) < len(header)
    ):
        raise RetinaError(
            f"{path}: the header must be 'frame,q_x,q_y,q_z,q_w' (sky), "
            "'frame,centre_x,centre_y,major,minor,angle_deg' or 'frame,x,y' (Moon: the limb "
            "ellipse, or one line per limb point) or 'frame,solved'; an unsolved frame has its "
            "values empty, or a 'solved' column at 0"
        )
    column = {name: i for i, name in enumerate(header)}
    results: dict[int, Found] = {}
    points: dict[int, list[list[float]]] = {}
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
        if frame < 0 or frame in results and not (values == POINT and frame in points):
            raise RetinaError(f"{where}: frame {frame} is negative or listed twice")
        solved = cells.get("solved", "1")
        if solved not in ("0", "1"):
            raise RetinaError(f"{where}: solved must be 0 or 1, got {solved!r}")
        if solved == "0" or not values or not cells[values[0]]:
            if frame in points:
                raise RetinaError(f"{where}: frame {frame} has limb points and is unsolved")
            results[frame] = None
            continue
        try:
            numbers = [float(cells[key]) for key in values]
        except ValueError:
            found = [cells[key] for key in values]
            raise RetinaError(
                f"{where}: {', '.join(values)} must be numbers, got {found}"
            ) from None
        if values == POINT:
            points.setdefault(frame, []).append(numbers)
            results[frame] = None  # until its points are all read
        else:
            results[frame] = (quaternion if values == QUATERNION else ellipse)(numbers, where)
    for frame, found in points.items():
        results[frame] = limb_points(found, f"{path}, frame {frame}")
    return results


def limb_points(values: Any, where: str) -> NDArray[np.float64]:
    """Limb points (N, 2) in camera px, at least MIN_LIMB_POINTS of them, finite."""
    try:
        points = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        points = np.full(1, np.nan)
    if points.ndim != 2 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
        raise RetinaError(f"{where}: limb points are [[x, y], ...] in camera px, finite")
    if len(points) < MIN_LIMB_POINTS:
        raise RetinaError(
            f"{where}: {len(points)} limb points; an ellipse needs at least {MIN_LIMB_POINTS}"
        )
    return points


def fitted_ellipse(points: NDArray[np.float64]) -> Ellipse:
    """The ellipse through limb points, least squares (Fitzgibbon's direct fit, OpenCV)."""
    (cx, cy), (width, height), angle = cv2.fitEllipseDirect(points.astype(np.float32))
    if width < height:  # OpenCV's angle is that of the first axis; ours is the major one's
        width, height, angle = height, width, angle + 90.0
    return Ellipse(np.array([cx, cy]), np.array([width, height]) / 2, float(angle % 180.0))


def limb_point_errors_px(truth: dict, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each point's distance to the intended limb along its ray from the limb's centre (px, +
    outside): |p| (1 - 1/s), with s the point's radius in units of the ellipse's."""
    angle = np.radians(truth["angle_deg"])
    offset = points - np.asarray(truth["centre_px"])
    u = offset @ [np.cos(angle), np.sin(angle)]
    v = offset @ [-np.sin(angle), np.cos(angle)]
    a, b = truth["radii_px"]
    scale = np.hypot(u / a, v / b)
    return np.hypot(u, v) * (1 - 1 / np.where(scale > 0, scale, np.inf))


def ellipse(values: Any, where: str) -> Ellipse:
    """A limb ellipse from [cx, cy, major, minor, angle_deg] (camera px, degrees)."""
    try:
        v = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        v = np.full(1, np.nan)
    if v.shape != (5,) or not np.all(np.isfinite(v)) or not v[2] >= v[3] > 0:
        raise RetinaError(
            f"{where}: an ellipse is [centre_x, centre_y, major, minor, angle_deg], finite, with "
            f"major >= minor > 0, got {values!r}"
        )
    return Ellipse(v[:2], v[2:4], float(v[4]))


def limb_score(truth: dict, found: Ellipse | NDArray | None) -> dict[str, Any]:
    """One Moon frame's score: the found ellipse's centre error (camera px and arcsec) and its
    mean radius error (px, signed: + too large) against the intended limb; for limb points, those
    of the ellipse fitted to them and the RMS of their distances to the limb."""
    if found is None:
        return {"solved": False, "centre_error_px": None, "centre_error_arcsec": None}
    points = None
    if not isinstance(found, Ellipse):
        points, found = found, fitted_ellipse(found)
    centre = float(np.hypot(*(found.centre_px - np.asarray(truth["centre_px"]))))
    radius = float(np.mean(found.radii_px) - np.mean(truth["radii_px"]))
    score = {
        "solved": True,
        "centre_error_px": centre,
        "centre_error_arcsec": centre * truth["arcsec_per_px"],
        "radius_error_px": radius,
    }
    if points is not None:
        errors = limb_point_errors_px(truth, points)
        score |= {"limb_points": len(points), "point_rms_px": float(np.sqrt(np.mean(errors**2)))}
    return score


def limb_summary(scores: list[dict]) -> dict[str, Any]:
    """A Moon campaign's `limb` summary of the algorithm: frames, solved_pct, and the centre and
    absolute radius errors' p50, p95, p99 and max over the solved frames."""
    solved = [score for score in scores if score["solved"]]

    def spread(values: list[float]) -> dict[str, float] | None:
        return summary(np.asarray(values)) if values else None

    return {
        "frames": len(scores),
        "solved_pct": 100.0 * len(solved) / len(scores) if scores else 0.0,
        "centre_error_arcsec": spread([s["centre_error_arcsec"] for s in solved]),
        "abs_radius_error_px": spread([abs(s["radius_error_px"]) for s in solved]),
        "point_rms_px": spread([s["point_rms_px"] for s in solved if "point_rms_px" in s]),
    }


def logged_truth(out: str | Path) -> tuple[str, dict[int, Any]]:
    """The kind ("sky" or "moon") of the campaign in `out` and each logged frame's truth: the
    attitude (ICRS -> camera) or the intended limb in the camera frame."""
    entries, _ = parse_log(Path(out))
    if not entries:
        raise RetinaError(f"{out} holds no logged frame; run the campaign first")
    truth: dict[int, Any] = {}
    for index, entry in entries.items():
        if "attitude_icrs_to_camera_quat" in entry:
            where = f"{out}, frame {index}"
            truth[index] = quaternion(entry["attitude_icrs_to_camera_quat"], where)
        elif isinstance(entry.get("limb_camera_ellipse"), dict):
            truth[index] = entry["limb_camera_ellipse"]
        else:
            raise RetinaError(
                f"{out}: frame {index} records no attitude or limb truth; results are scored "
                "against sky and Moon campaigns"
            )
    kinds = {isinstance(t, Rotation) for t in truth.values()}
    if len(kinds) > 1:
        raise RetinaError(f"{out}: its frames mix sky and Moon truths; it is not one campaign")
    return ("sky" if kinds == {True} else "moon"), truth


def score_results(out: str | Path, results: str | Path) -> dict[str, Any]:
    """The scores of the results file against the campaign's truth, frame by frame and summed up
    (sky: as the summary's `attitude`; Moon: `limb`); frames the results do not list count as
    unsolved."""
    kind, truth = logged_truth(out)
    found = read_results(results)
    unknown = sorted(set(found) - set(truth))
    if unknown:
        raise RetinaError(
            f"{results} lists frames the campaign in {out} did not log: {unknown[:5]}; score "
            "the results of this campaign"
        )
    wrong = [
        k for k, v in found.items() if v is not None and isinstance(v, Rotation) != (kind == "sky")
    ]
    if wrong:
        expected = (
            "attitudes (q_x,...)"
            if kind == "sky"
            else "limb ellipses (centre_x,...) or limb points (x,y)"
        )
        raise RetinaError(f"{results}: the campaign in {out} is a {kind} campaign: give {expected}")
    if kind == "moon":
        scores = {k: limb_score(truth[k], found.get(k)) for k in sorted(truth)}
        return {
            "limb": limb_summary(list(scores.values())),
            "per_frame": [{"frame": k, **score} for k, score in scores.items()],
            "unlisted_frames": sorted(set(truth) - set(found)),
        }
    frame_scores = {k: frame_score(truth[k], found.get(k)) for k in sorted(truth)}
    return {
        "attitude": attitude_summary(list(frame_scores.values())),
        "per_frame": [{"frame": k, **score.as_dict()} for k, score in frame_scores.items()],
        "unlisted_frames": sorted(set(truth) - set(found)),
    }


def run_algorithm(
    command: str, frame_path: Path, truth: Rotation | dict, timeout_s: float = ALGORITHM_TIMEOUT_S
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
        sky = isinstance(truth, Rotation)
        if answer.get("solved") is False:
            unsolved = FrameScore(False).as_dict() if sky else limb_score(truth, None)
            return {"error": None} | unsolved
        if sky:
            estimate = quaternion(answer.get("q"), "the algorithm's answer")
            return {"error": None, "q": estimate.as_quat().tolist()} | frame_score(
                truth, estimate
            ).as_dict()
        if "limb_points" in answer:
            points = limb_points(answer["limb_points"], "the algorithm's answer")
            return {"error": None} | limb_score(truth, points)
        found = ellipse(answer.get("ellipse"), "the algorithm's answer")
        return {"error": None, "ellipse": answer["ellipse"]} | limb_score(truth, found)
    except (ValueError, RetinaError) as error:
        reason = str(error) if isinstance(error, RetinaError) else "not one JSON object"
        answers = '{"q": [...]}, {"ellipse": [...]}, {"limb_points": [...]} or {"solved": false}'
        return _failed(f"printed no {answers} line ({reason})")


def _failed(reason: str) -> dict[str, Any]:
    return {"error": reason} | FrameScore(False).as_dict()


def algorithm_summary(kind: str, entries: list[dict]) -> dict[str, Any]:
    """The algorithm's results logged with the frames, summed up as `attitude` (sky) or `limb`
    (Moon) summaries are (a failed run: unsolved)."""
    results = [entry.get("algorithm") or {"solved": False} for entry in entries]
    if kind == "moon":
        return limb_summary([r if r.get("solved") else {"solved": False} for r in results])
    return attitude_summary([FrameScore.from_dict(result) for result in results])
