"""retina tolerance: the HIL accuracy a design reaches under its mounting tolerances."""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time

from hardware.config import resource_file
from retina_gui.cli import add_json_flag
from retina_gui.cli.arguments import (
    integer,
    pathname,
    real,
    scheduler_address,
    seed,
    writable_file,
)
from retina_gui.cli.design import reachable_scheduler, search_progress
from retina_gui.core.design.facility import load_design
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.tolerance.analysis import preset_for_objective, tolerance_analysis
from retina_gui.core.tolerance.tolerances import Tolerances, load_tolerances

MAX_TRIALS = 100_000


def check_tolerance(args: argparse.Namespace) -> dict:
    """The design, the camera, the tolerance file, the cluster and the output, before a trial."""
    load_design(resource_file("designs", str(args.design)))
    preset_for_objective(args.objective)
    tolerances = load_tolerances(args.tolerances) if args.tolerances else Tolerances()
    if args.out is not None:
        writable_file(args.out, "--out", (".json",))
    if args.scheduler is not None:
        reachable_scheduler(args.scheduler)
    return {"tolerances": tolerances}


def run_tolerance(args: argparse.Namespace, tolerances: Tolerances) -> dict:
    start, cancel = time.perf_counter(), threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C keeps the trials
    try:
        report = tolerance_analysis(
            args.design,
            args.objective,
            args.trials,
            tolerances,
            first_seed=args.seed,
            calibrate=not args.no_calibration,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=search_progress(start, every_s=10.0, command="tolerance"),
            cancel=cancel,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    document = report.to_json()
    if args.out is not None:
        write_text_atomic(args.out, json.dumps(document, indent=1))
    shown = {key: document[key] for key in ("design", "objective_mm", "trials_run", "cancelled")}
    shown |= {"runtime_s": document["runtime_s"], "summary": document["summary"]}
    shown["sensitivity"] = {
        f"{row['figure']} <- {row['tolerance']}": row["share"] for row in document["sensitivity"]
    }
    if args.out is not None:
        shown["out"] = str(args.out)
    return document if args.json else shown


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "tolerance",
        help="Monte Carlo tolerance analysis of a design: calibration and compensated accuracy",
        description="Monte Carlo trials of the design's twin with mounting errors drawn within "
        "the tolerances (decentre, tilt and spacing of every lens and stage), each focused, "
        "calibrated headless and validated with sub-pixel compensation; percentiles over the "
        "trials beside the nominal twin's figures, and the sensitivity of each figure to each "
        "tolerance (its share of the figure's variance over the trials).",
    )
    parser.add_argument(
        "--design", required=True, metavar="FILE", help="design file or shipped design name"
    )
    parser.add_argument(
        "--objective",
        type=real("the objective focal length", 0.0, 10_000.0),
        required=True,
        metavar="MM",
        help="the camera's focal length (a shipped camera preset has it)",
    )
    parser.add_argument(
        "--trials",
        type=integer("the trials", 1, MAX_TRIALS),
        required=True,
        metavar="N",
        help=f"Monte Carlo trials, 1 to {MAX_TRIALS} (the sensitivity needs at least 10)",
    )
    parser.add_argument(
        "--tolerances",
        type=pathname,
        metavar="FILE.toml",
        help="format_version = 1 and a [tolerances] table (default: lens tubes in rail carriers)",
    )
    parser.add_argument("--seed", type=seed, default=1, help="the first trial's seed")
    parser.add_argument(
        "--workers",
        type=integer("the local worker processes", 1, 256),
        default=1,
        help="local worker processes (default 1: in this process)",
    )
    parser.add_argument(
        "--scheduler",
        type=scheduler_address,
        metavar="ADDRESS",
        help="Dask scheduler (tcp://host:port)",
    )
    parser.add_argument(
        "--no-calibration",
        action="store_true",
        help="spot table and coverage only (no calibration or validation: seconds faster a trial)",
    )
    parser.add_argument("--out", type=pathname, metavar="FILE.json", help="the whole report")
    add_json_flag(parser)
    parser.set_defaults(func=run_tolerance, check=check_tolerance)
