"""`retina radiometry`: the display's DN response, the panel's emission map and the camera's
linearity measured through a geometric calibration, written as a radiometric file.

A command of its own, not `retina calibrate --radiometric`: it needs a calibration to place its
apertures, shares none of the geometric fit's options, and is repeated on its own schedule."""

from __future__ import annotations

import argparse
import hashlib
import sys
from contextlib import closing

from hardware.profile import load_bench, parse_profile
from retina_gui.cli import add_bench_flags, add_json_flag, add_other_bench_flag, warn
from retina_gui.cli.arguments import pathname, readable_file, writable_file
from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.radiometry.pipeline import measure_radiometry
from retina_gui.core.radiometry.radiometric_file import save_radiometry


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "radiometry", help="display response, emission map and camera linearity of a bench"
    )
    add_bench_flags(parser)
    parser.add_argument(
        "--calibration", type=pathname, required=True, help="the bench's calibration JSON"
    )
    parser.add_argument(
        "-o",
        "--out",
        type=pathname,
        required=True,
        metavar="FILE.json",
        help="radiometric file to write (its emission map goes beside it, FILE.emission.*.npz)",
    )
    parser.add_argument(
        "--no-emission", action="store_true", help="measure the response only (about 10 s)"
    )
    add_other_bench_flag(parser)
    add_json_flag(parser)
    parser.set_defaults(func=_radiometry, check=_check)


def _check(args: argparse.Namespace) -> dict:
    path = readable_file(args.calibration, "--calibration")
    calibration = load_calibration(path)
    parse_profile(args.bench, args.seed)
    writable_file(args.out, "--out", (".json",))
    return {"calibration": calibration, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def _progress(done: int, total: int, step: str) -> None:
    print(f"\rretina radiometry: {step} ({done}/{total})\033[K", end="", file=sys.stderr)


def _radiometry(args: argparse.Namespace, calibration: Calibration, sha256: str) -> dict:
    live = sys.stderr.isatty()  # a progress line for a person, none in a script's log
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        try:
            run = measure_radiometry(
                bench,
                calibration,
                args.bench,
                emission=not args.no_emission,
                calibration_sha256=sha256,
                allow_other_bench=args.allow_other_bench,
                progress=_progress if live else None,
            )
        finally:
            if live:
                print(file=sys.stderr)
    warn("radiometry", run.warnings)
    path = save_radiometry(args.out, run.radiometry)
    stats = run.radiometry.statistics
    camera = run.radiometry.camera
    result = {
        "radiometry": str(path),
        "response_deviation_from_nominal_percent": 100 * stats["response_deviation_from_nominal"],
        "nominal_gamma": stats["nominal_gamma"],
        "response_knots": stats["response"]["knots"],
        "black_level_dn": camera.black_level_dn,
        "camera_noise_dn": camera.noise_dn,
        "linearity_max_deviation_percent": 100 * camera.max_deviation,
        "linear_limit_dn": camera.linear_limit_dn,
        "response_seconds": stats["response"]["seconds"],
    }
    emission = stats.get("emission")
    if emission is not None:
        result.update(
            emission_rms_percent=100 * emission["emission_rms"],
            emission_noise_rms_percent=100 * emission["noise_rms"],
            emission_patterns=emission["patterns"],
            emission_pixels=emission["measured_pixels"],
            emission_seconds=emission["seconds"],
            single_pixel_deviation_percent=100 * emission["sparse_response"]["max_deviation"],
        )
    result.update(seconds=stats["seconds"], warnings=run.warnings)
    return result
