"""`retina campaign`: feed a sequence of compensated star fields or Moon scenes to the camera."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from contextlib import closing
from pathlib import Path

from hardware.profile import load_bench, parse_profile
from retina_gui.cli import add_bench_flags, add_json_flag, add_other_bench_flag, warn
from retina_gui.cli.arguments import pathname, readable_file, real, writable_directory
from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.compensation.health import HEALTH_RATIO
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import CampaignSpec, load_campaign_spec, run_campaign
from retina_gui.core.hil.campaign.algorithm import ALGORITHM_TIMEOUT_S, score_results

PROGRESS_STEPS = 10  # progress lines on stderr: about every tenth of the frames


def register(subparsers: argparse._SubParsersAction) -> None:
    campaign = subparsers.add_parser(
        "campaign",
        help="HIL campaign of star fields, Moon scenes or the real sky; `campaign score` scores "
        "an algorithm's results against a sky campaign's truth",
    )
    campaign.add_argument(
        "action", nargs="?", choices=("score",), help="score --results against the campaign"
    )
    add_bench_flags(campaign)
    campaign.add_argument("--calibration", type=pathname, help="calibration JSON (to run)")
    campaign.add_argument("--spec", type=pathname, help="campaign spec TOML (to run)")
    campaign.add_argument(
        "--out", type=pathname, required=True, help="directory (resumed if present)"
    )
    campaign.add_argument(
        "--results",
        type=pathname,
        help="score: the algorithm's CSV, frame,q_x,q_y,q_z,q_w (sky), "
        "frame,centre_x,centre_y,major,minor,angle_deg or frame,x,y (Moon), or frame,solved",
    )
    campaign.add_argument(
        "--algorithm",
        help='a command run on each frame as it is acquired, "{frame}" its TIFF path, '
        'printing one JSON line: sky {"q": [x, y, z, w]}, Moon {"ellipse": [cx, cy, major, '
        'minor, angle_deg]} or {"limb_points": [[x, y], ...]}, or {"solved": false}',
    )
    campaign.add_argument(
        "--algorithm-timeout-s",
        type=real("the algorithm timeout", high=3600.0, unit=" s"),
        default=ALGORITHM_TIMEOUT_S,
        help=f"seconds the command may take per frame (default {ALGORITHM_TIMEOUT_S:g})",
    )
    campaign.add_argument(
        "--health-ratio",
        type=real("the health ratio", high=math.inf, unit=""),
        help="refuse to start when a quick validation's p99 exceeds this many times the "
        f"calibration's residual p99 (default {HEALTH_RATIO:g})",
    )
    campaign.add_argument(
        "--no-health-check", action="store_true", help="start without the calibration check"
    )
    add_other_bench_flag(campaign)
    add_json_flag(campaign)
    campaign.set_defaults(func=_campaign, check=_check_campaign)


def _report_progress(done: int, total: int) -> None:
    """A line on stderr each time another tenth of the frames is done."""
    if done * PROGRESS_STEPS // total > (done - 1) * PROGRESS_STEPS // total:
        print(f"campaign: {done}/{total} frames", file=sys.stderr)


def _check_campaign(args: argparse.Namespace) -> dict:
    """The spec, the calibration, the profile (no device opened) and the output directory; for
    `score`, the results file and the campaign's truth."""
    if args.action == "score":
        for name in ("calibration", "spec", "algorithm"):
            if getattr(args, name) is not None:
                raise RetinaError(f"--{name} runs a campaign; `campaign score` reads --out only")
        if args.results is None:
            raise RetinaError("`campaign score` needs --results FILE.csv (the algorithm's output)")
        args.func = _score
        return {"results": readable_file(args.results, "--results")}
    if args.calibration is None or args.spec is None:
        raise RetinaError("a campaign needs --calibration FILE.json and --spec FILE.toml")
    if args.results is not None:
        raise RetinaError("--results is scored by `retina campaign score --out DIR --results F`")
    if args.algorithm is not None and not shlex.split(args.algorithm):
        raise RetinaError('--algorithm is empty; give the command, e.g. "mytracker {frame}"')
    if args.no_health_check and args.health_ratio is not None:
        raise RetinaError("--health-ratio sets the health check that --no-health-check skips")
    spec = load_campaign_spec(readable_file(args.spec, "--spec"))
    calibration = load_calibration(readable_file(args.calibration, "--calibration"))
    parse_profile(args.bench, args.seed)
    writable_directory(args.out, "--out")
    return {"spec": spec, "calibration": calibration}


def _campaign(args: argparse.Namespace, spec: CampaignSpec, calibration: Calibration) -> dict:
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        summary = run_campaign(
            bench,
            calibration,
            spec,
            args.out,
            _report_progress,
            allow_other_bench=args.allow_other_bench,
            health_ratio=None if args.no_health_check else args.health_ratio or HEALTH_RATIO,
            on_warning=lambda warning: warn("campaign", [warning]),  # said before the frames
            algorithm=args.algorithm,
            algorithm_timeout_s=args.algorithm_timeout_s,
        )
    result = summary.to_dict()
    if not args.json:  # human text: one block per frame
        result["per_frame"] = {f"frame {entry['frame']}": entry for entry in result["per_frame"]}
    return result


def _score(args: argparse.Namespace, results: Path) -> dict:
    return score_results(args.out, results)
