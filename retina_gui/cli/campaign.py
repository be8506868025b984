"""`retina campaign`: feed a sequence of compensated star fields or Moon scenes to the camera."""

from __future__ import annotations

import argparse
import sys
from contextlib import closing
from pathlib import Path

from hardware.profile import load_bench
from retina_gui.cli import add_json_flag
from retina_gui.core.calibration.calibration_file import load_calibration
from retina_gui.core.hil.campaign import calibration_warnings, load_campaign_spec, run_campaign

PROGRESS_STEPS = 10  # progress lines on stderr: about every tenth of the frames


def register(subparsers: argparse._SubParsersAction) -> None:
    campaign = subparsers.add_parser("campaign", help="HIL campaign of star fields or Moon scenes")
    campaign.add_argument("--bench", default="sim", help="profile name or .toml path")
    campaign.add_argument("--seed", type=int, default=None, help="simulated bench seed")
    campaign.add_argument("--calibration", type=Path, required=True, help="calibration JSON")
    campaign.add_argument("--spec", type=Path, required=True, help="campaign spec TOML")
    campaign.add_argument("--out", type=Path, required=True, help="directory (resumed if present)")
    add_json_flag(campaign)
    campaign.set_defaults(func=_campaign)


def _report_progress(done: int, total: int) -> None:
    """A line on stderr each time another tenth of the frames is done."""
    if done * PROGRESS_STEPS // total > (done - 1) * PROGRESS_STEPS // total:
        print(f"campaign: {done}/{total} frames", file=sys.stderr)


def _campaign(args: argparse.Namespace) -> dict:
    spec = load_campaign_spec(args.spec)
    calibration = load_calibration(args.calibration)
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        for warning in calibration_warnings(bench, calibration):
            print(f"campaign: warning: {warning}", file=sys.stderr)
        result = run_campaign(bench, calibration, spec, args.out, _report_progress).to_dict()
    if not args.json:  # human text: one block per frame
        result["per_frame"] = {f"frame {entry['frame']}": entry for entry in result["per_frame"]}
    return result
