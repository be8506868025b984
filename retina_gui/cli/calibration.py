"""`retina calibrate`, `validate`, `compensate` and `drift` (paper section 5)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from contextlib import closing
from pathlib import Path

import numpy as np

from hardware.base import Bench, HardwareError
from hardware.profile import load_bench
from hardware.sim import sim_clock
from retina_gui.cli import add_json_flag, add_other_bench_flag, warn
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import load_calibration
from retina_gui.core.calibration.error_model import ROBUST_CHOICES
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.calibration.projection import project_ideal
from retina_gui.core.calibration.report import write_error_figures
from retina_gui.core.compensation.thermal import fit_drift, monitor_drift
from retina_gui.core.compensation.validation import MODES, validate_bench
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import atomic_path, write_text_atomic
from retina_gui.core.storage.paths import new_session_dir

TIFF_SUFFIXES = (".tif", ".tiff")
DRIFT_KIND = "retina-drift"
DRIFT_FORMAT_VERSION = 1


def _add_bench_run(parser: argparse.ArgumentParser) -> None:
    """Options of a run on a bench: the bench, its seed, the session directory, the figures."""
    parser.add_argument("--bench", default="sim", help="profile name or .toml path")
    parser.add_argument("--seed", type=int, default=None, help="simulated bench seed")
    parser.add_argument("--session", type=Path, help="directory to keep (and resume) captures")
    parser.add_argument("--save-frames", action="store_true", help="keep frames in --session")
    parser.add_argument("--report", type=Path, help="directory for PNG error figures")


def register(subparsers: argparse._SubParsersAction) -> None:
    calibrate = subparsers.add_parser("calibrate", help="geometric calibration of a bench")
    calibrate.add_argument("--out", type=Path, required=True, help="calibration JSON to write")
    calibrate.add_argument("--degree", type=int, default=None, help="polynomial degree (auto)")
    calibrate.add_argument("--model", choices=("polynomial", "homography"), default="polynomial")
    calibrate.add_argument("--robust", choices=ROBUST_CHOICES, default=None, help="IRLS loss")
    calibrate.add_argument("--intrinsics", type=Path, help="OpenCV camera calibration file")
    _add_bench_run(calibrate)
    add_json_flag(calibrate)
    calibrate.set_defaults(func=_calibrate)

    validate = subparsers.add_parser("validate", help="compensation on never-seen patterns")
    validate.add_argument("--calibration", type=Path, required=True, help="calibration JSON")
    validate.add_argument("--mode", choices=MODES, default="subpixel", help="compensation")
    validate.add_argument("--points", type=int, default=2000, help="number of targets")
    _add_bench_run(validate)
    add_other_bench_flag(validate)
    add_json_flag(validate)
    validate.set_defaults(func=_validate)

    drift = subparsers.add_parser("drift", help="thermal stability of a calibration (5.4)")
    drift.add_argument("--bench", default="sim", help="profile name or .toml path")
    drift.add_argument("--seed", type=int, default=None, help="simulated bench seed")
    drift.add_argument("--calibration", type=Path, required=True, help="calibration JSON")
    drift.add_argument("--samples", type=int, required=True, help="validations (>= 3)")
    drift.add_argument("--interval-s", type=float, required=True, help="seconds between them")
    drift.add_argument("--mode", choices=("subpixel", "pixelic"), default="subpixel")
    drift.add_argument("--points", type=int, default=300, help="targets per validation")
    drift.add_argument("--out", type=Path, help="JSON file for the samples and the fit")
    add_other_bench_flag(drift)
    add_json_flag(drift)
    drift.set_defaults(func=_drift)

    compensate = subparsers.add_parser("compensate", help="pixelic upstream remap of an image")
    compensate.add_argument("--calibration", type=Path, required=True, help="calibration JSON")
    compensate.add_argument("input", type=Path, metavar="IN_IMAGE")
    compensate.add_argument("output", type=Path, metavar="OUT_IMAGE")
    compensate.add_argument(
        "--bench", help="the bench the image will be shown on: its calibration is checked"
    )
    compensate.add_argument("--seed", type=int, default=None, help="simulated bench seed")
    add_other_bench_flag(compensate)
    add_json_flag(compensate)
    compensate.set_defaults(func=_compensate)


def _calibrate(args: argparse.Namespace) -> dict:
    intrinsics = load_opencv_intrinsics(args.intrinsics) if args.intrinsics else None
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        if args.session is None:  # captures always land somewhere an interruption can resume
            seed = bench.settings.get("seed")
            name = Path(args.bench).stem + (f"-seed{seed}" if seed is not None else "")
            args.session = new_session_dir("calibration-sessions", name)
            print(
                f"retina calibrate: captures go to {args.session}; if interrupted, run again "
                f"with --session {args.session} to resume",
                file=sys.stderr,
            )
        run = calibrate_bench(
            bench,
            profile=args.bench,
            degree=args.degree,
            model_kind=args.model,
            robust=args.robust,
            intrinsics=intrinsics,
            session_dir=args.session,
            save_frames=args.save_frames,
        )
    path = run.calibration.save(args.out)
    stats = run.calibration.statistics
    result = {key: stats[key] for key in ("points", "degree", "residual_arcsec", "residual_px")}
    result.update(
        camera_ifov_arcsec=stats["camera_ifov_arcsec"],
        screen_ifov_arcsec=stats["screen_ifov_arcsec"],
        unmatched_dots=stats["unmatched_dots"],
        calibration=str(path),
    )
    if args.report:
        positions = project_ideal(run.los_camera, run.calibration.camera)
        figures = write_error_figures(
            args.report,
            "calibration",
            run.residual_arcsec,
            run.residual_px,
            stats["camera_ifov_arcsec"],
            stats["screen_ifov_arcsec"],
            positions,
        )
        result["report"] = [str(p) for p in figures]
    return result


def _validate(args: argparse.Namespace) -> dict:
    calibration = load_calibration(args.calibration)
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        run = validate_bench(
            bench,
            calibration,
            args.mode,
            args.points,
            session_dir=args.session,
            save_frames=args.save_frames,
            allow_other_bench=args.allow_other_bench,
        )
    warn("validate", run.warnings)
    result = {**run.statistics, "warnings": run.warnings}
    if args.report:
        intended = calibration.screen.los(run.targets_px)
        figures = write_error_figures(
            args.report,
            f"validation_{args.mode}",
            run.error_arcsec,
            run.error_px,
            result["camera_ifov_arcsec"],
            result["screen_ifov_arcsec"],
            project_ideal(intended, calibration.camera),
        )
        result["report"] = [str(p) for p in figures]
    return result


def _bench_wait(bench: Bench) -> Callable[[float], None]:
    """A simulated bench lets its simulated time pass; real hardware waits in real time."""
    try:
        return sim_clock(bench).advance
    except HardwareError:
        return time.sleep


def _drift(args: argparse.Namespace) -> dict:
    if args.samples < 3:
        raise RetinaError(f"--samples {args.samples}: a drift fit needs at least 3 samples")
    calibration = load_calibration(args.calibration)
    calibration_temperature_c = calibration.metadata.get("temperature_c")
    if calibration_temperature_c is None:
        raise RetinaError(
            f"{args.calibration} records no temperature_c: recalibrate with `retina calibrate`"
        )
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        warnings = check_calibration_bench(calibration, bench, args.allow_other_bench)
        warn("drift", warnings)
        samples = monitor_drift(
            bench,
            calibration,
            args.samples,
            args.interval_s,
            wait=_bench_wait(bench),
            mode=args.mode,
            n_points=args.points,
            allow_other_bench=args.allow_other_bench,
        )
    fit = fit_drift(samples, float(calibration_temperature_c))
    result = {
        "samples": [
            {
                "time_s": s.time_s - samples[0].time_s,
                "temperature_c": s.temperature_c,
                "mean_arcsec": s.mean_arcsec.tolist(),
                "std_arcsec": s.std_arcsec.tolist(),
            }
            for s in samples
        ],
        "slope_arcsec_per_c": fit.slope_arcsec_per_c.tolist(),
        "offset_at_calibration_arcsec": fit.offset_at_calibration_arcsec.tolist(),
        "derivative_correlation": fit.derivative_correlation,
        "warnings": warnings,
    }
    if args.out:
        document = {"kind": DRIFT_KIND, "format_version": DRIFT_FORMAT_VERSION, **result}
        write_text_atomic(args.out, json.dumps(document, indent=1))
        result["out"] = str(args.out)
    return result


def _read_image(path: Path) -> np.ndarray:
    import cv2

    if path.suffix.lower() in TIFF_SUFFIXES:
        import tifffile

        return tifffile.imread(path)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RetinaError(f"{path} is not a readable image (PNG, TIFF, ...)")
    return image


def _write_image(path: Path, image: np.ndarray) -> None:
    import cv2

    with atomic_path(path) as temporary:
        if path.suffix.lower() in TIFF_SUFFIXES:
            import tifffile

            tifffile.imwrite(temporary, image)
        elif not cv2.imwrite(str(temporary), image):
            raise RetinaError(f"cannot write {path}: use a .png or .tif name")


def _compensate(args: argparse.Namespace) -> dict:
    from retina_gui.core.compensation.pixelic import PixelicCompensator

    calibration = load_calibration(args.calibration)
    warnings = []
    if args.bench is not None:  # the image is for this bench: its calibration must be this one's
        with closing(load_bench(args.bench, seed=args.seed)) as bench:
            warnings = check_calibration_bench(calibration, bench, args.allow_other_bench)
        warn("compensate", warnings)
    if not args.input.is_file():
        raise RetinaError(f"input image {args.input} does not exist")
    image = _read_image(args.input)
    compensated = PixelicCompensator(calibration).apply(image)
    _write_image(args.output, compensated)
    return {
        "input": str(args.input),
        "output": str(args.output),
        "width": int(compensated.shape[1]),
        "height": int(compensated.shape[0]),
        "dtype": str(compensated.dtype),
        "warnings": warnings,
    }
