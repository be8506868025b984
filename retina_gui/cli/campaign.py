"""`retina campaign`: feed a sequence of compensated star fields or Moon scenes to the camera."""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import closing

from hardware.profile import load_bench, parse_profile
from retina_gui.cli import add_json_flag, add_other_bench_flag, warn
from retina_gui.cli.arguments import pathname, readable_file, real, seed, writable_directory
from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.compensation.health import HEALTH_RATIO
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import CampaignSpec, load_campaign_spec, run_campaign

PROGRESS_STEPS = 10  # progress lines on stderr: about every tenth of the frames


def register(subparsers: argparse._SubParsersAction) -> None:
    campaign = subparsers.add_parser("campaign", help="HIL campaign of star fields or Moon scenes")
    campaign.add_argument("--bench", default="sim", help="profile name or .toml path")
    campaign.add_argument("--seed", type=seed, default=None, help="simulated bench seed")
    campaign.add_argument("--calibration", type=pathname, required=True, help="calibration JSON")
    campaign.add_argument("--spec", type=pathname, required=True, help="campaign spec TOML")
    campaign.add_argument(
        "--out", type=pathname, required=True, help="directory (resumed if present)"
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
    """The spec, the calibration, the profile (no device opened) and the output directory."""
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
        )
    result = summary.to_dict()
    if not args.json:  # human text: one block per frame
        result["per_frame"] = {f"frame {entry['frame']}": entry for entry in result["per_frame"]}
    return result
