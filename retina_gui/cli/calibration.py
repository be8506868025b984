"""`retina calibrate`, `validate`, `compensate` and `drift` (paper section 5)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from contextlib import closing, nullcontext
from pathlib import Path

import numpy as np

from hardware.base import CameraIntrinsics, RadiometricCurve
from hardware.profile import load_bench, parse_profile
from retina_gui.cli import add_json_flag, add_other_bench_flag, warn
from retina_gui.cli.arguments import (
    integer,
    pathname,
    readable_file,
    real,
    seed,
    writable_directory,
    writable_file,
)
from retina_gui.core.calibration.bench_match import check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.calibration.error_model import DEGREES, ROBUST_CHOICES
from retina_gui.core.calibration.intrinsics import load_opencv_intrinsics
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.calibration.projection import project_ideal
from retina_gui.core.calibration.report import write_error_figures
from retina_gui.core.compensation.drift_file import (
    DRIFT_MODES,
    MAX_INTERVAL_S,
    MAX_SAMPLES,
    MIN_SAMPLES,
    DriftSettings,
    calibration_temperature,
    drift_document,
    write_drift,
)
from retina_gui.core.compensation.radiometric_validation import KINDS, validate_radiometry
from retina_gui.core.compensation.thermal import DriftSample, bench_wait, fit_drift, monitor_drift
from retina_gui.core.compensation.validation import MAX_POINTS, MIN_POINTS, MODES, validate_bench
from retina_gui.core.errors import RetinaError
from retina_gui.core.radiometry.radiometric_file import (
    Radiometry,
    check_radiometry_bench,
    load_radiometry,
)
from retina_gui.core.storage.atomic import atomic_path
from retina_gui.core.storage.lock import file_lock
from retina_gui.core.storage.paths import new_session_dir

TIFF_SUFFIXES = (".tif", ".tiff")
OUT_SUFFIXES = (".png", *TIFF_SUFFIXES)  # lossless: a compensated image is exact to the pixel
REMAP_DTYPES = ("uint8", "uint16", "int16", "float32", "float64")  # what cv2.remap takes
PNG_DTYPES = ("uint8", "uint16")
RADIOMETRIC = "radiometric"  # validate's flux mode beside the geometric MODES


def _add_bench(
    parser: argparse.ArgumentParser,
    default: str | None = "sim",
    text: str = "profile name or .toml path",
) -> None:
    parser.add_argument("--bench", default=default, help=text)
    parser.add_argument("--seed", type=seed, default=None, help="simulated bench seed")


def _add_bench_run(parser: argparse.ArgumentParser) -> None:
    """Options of a run on a bench: the bench, its seed, the session directory, the figures."""
    _add_bench(parser)
    parser.add_argument("--session", type=pathname, help="directory to keep (and resume) captures")
    parser.add_argument("--save-frames", action="store_true", help="keep frames in --session")
    parser.add_argument("--report", type=pathname, help="directory for PNG error figures")


TARGETS = integer(
    "the number of targets",
    MIN_POINTS,
    MAX_POINTS,
    f"at least {MIN_POINTS} targets for robust association and percentiles",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    calibrate = subparsers.add_parser("calibrate", help="geometric calibration of a bench")
    calibrate.add_argument(
        "--out", type=pathname, required=True, metavar="FILE.json", help="calibration JSON to write"
    )
    calibrate.add_argument(
        "--degree",
        type=integer("polynomial degree", DEGREES[0], DEGREES[-1]),
        default=None,
        help=f"polynomial degree, {DEGREES[0]} to {DEGREES[-1]} (default: by held-out error)",
    )
    calibrate.add_argument("--model", choices=("polynomial", "homography"), default="polynomial")
    calibrate.add_argument("--robust", choices=ROBUST_CHOICES, default=None, help="IRLS loss")
    calibrate.add_argument("--intrinsics", type=pathname, help="OpenCV camera calibration file")
    _add_bench_run(calibrate)
    add_json_flag(calibrate)
    calibrate.set_defaults(func=_calibrate, check=_check_calibrate)

    validate = subparsers.add_parser("validate", help="compensation on never-seen patterns")
    validate.add_argument("--calibration", type=pathname, required=True, help="calibration JSON")
    validate.add_argument(
        "--mode",
        choices=(*MODES, RADIOMETRIC),
        default="subpixel",
        help=f"compensation ({RADIOMETRIC}: point-source and flat-field fluxes)",
    )
    validate.add_argument(
        "--points",
        type=TARGETS,
        default=None,
        help=f"number of targets (default 2000, {RADIOMETRIC} 600)",
    )
    _add_radiometry(validate, f"with --mode {RADIOMETRIC}: also show the sources through it")
    _add_bench_run(validate)
    add_other_bench_flag(validate)
    add_json_flag(validate)
    validate.set_defaults(func=_run_validate, check=_check_validate)

    drift = subparsers.add_parser("drift", help="thermal stability of a calibration (5.4)")
    _add_bench(drift)
    drift.add_argument("--calibration", type=pathname, required=True, help="calibration JSON")
    drift.add_argument(
        "--samples",
        type=integer(
            "the number of samples",
            MIN_SAMPLES,
            MAX_SAMPLES,
            f"a drift fit needs at least {MIN_SAMPLES} samples",
        ),
        required=True,
        help=f"validations, {MIN_SAMPLES} to {MAX_SAMPLES}",
    )
    drift.add_argument(
        "--interval-s",
        type=real("the interval", 0.0, MAX_INTERVAL_S, unit="s"),
        required=True,
        help=f"seconds between them (at most {MAX_INTERVAL_S:g}, a week)",
    )
    drift.add_argument("--mode", choices=DRIFT_MODES, default="subpixel")
    drift.add_argument("--points", type=TARGETS, default=300, help="targets per validation")
    drift.add_argument(
        "--out", type=pathname, metavar="FILE.json", help="JSON file for the samples and the fit"
    )
    add_other_bench_flag(drift)
    add_json_flag(drift)
    drift.set_defaults(func=_drift, check=_check_drift)

    compensate = subparsers.add_parser("compensate", help="pixelic upstream remap of an image")
    compensate.add_argument("--calibration", type=pathname, required=True, help="calibration JSON")
    compensate.add_argument("input", type=pathname, metavar="IN_IMAGE", help="PNG, TIFF, ...")
    compensate.add_argument(
        "output", type=pathname, metavar="OUT_IMAGE", help=f"{' or '.join(OUT_SUFFIXES)} file"
    )
    _add_bench(compensate, None, "the bench the image will be shown on: its calibration is checked")
    _add_radiometry(compensate, "show the image at its radiance through it (one-channel DN image)")
    add_other_bench_flag(compensate)
    add_json_flag(compensate)
    compensate.set_defaults(func=_compensate, check=_check_compensate)


def _add_radiometry(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument(
        "--radiometry", type=pathname, metavar="FILE.json", help=f"radiometric file: {text}"
    )


def _calibration(args: argparse.Namespace) -> Calibration:
    return load_calibration(readable_file(args.calibration, "--calibration"))


def _radiometry(args: argparse.Namespace, calibration: Calibration) -> Radiometry | None:
    """The --radiometry file, read, of the calibration's display size (refused otherwise)."""
    if args.radiometry is None:
        return None
    radiometry = load_radiometry(readable_file(args.radiometry, "--radiometry"))
    size = radiometry.metadata.get("display_size")
    screen = [calibration.screen.width, calibration.screen.height]
    if size is not None and size != screen:
        raise RetinaError(
            f"{args.radiometry} was measured on a display of {size[0]} x {size[1]} px, the "
            f"calibration's is {screen[0]} x {screen[1]}: measure this bench's radiometry "
            "(`retina radiometry`)"
        )
    return radiometry


def _check_run(args: argparse.Namespace) -> None:
    """The bench profile (read, no device opened) and the directories of a run."""
    parse_profile(args.bench, args.seed)
    for option, directory in (("--session", args.session), ("--report", args.report)):
        if directory is not None:
            writable_directory(directory, option)


def _check_calibrate(args: argparse.Namespace) -> dict:
    if args.model == "homography" and (args.degree, args.robust) != (None, None):
        raise RetinaError("--degree and --robust fit the polynomial model, not --model homography")
    intrinsics = None
    if args.intrinsics:
        intrinsics = load_opencv_intrinsics(readable_file(args.intrinsics, "--intrinsics"))
    _check_run(args)
    session = args.session
    if session is None:  # captures always land somewhere an interruption can resume
        seed_part = f"-seed{args.seed}" if args.seed is not None else ""
        session = new_session_dir("calibration-sessions", Path(args.bench).stem + seed_part)
        writable_directory(session, "the session directory")
    writable_file(args.out, "--out", (".json",))
    return {"intrinsics": intrinsics, "session": session}


def _calibrate(
    args: argparse.Namespace, intrinsics: CameraIntrinsics | None, session: Path
) -> dict:
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        if args.session is None:
            print(
                f"retina calibrate: captures go to {session}; if interrupted, run again "
                f"with --session {session} to resume",
                file=sys.stderr,
            )
        run = calibrate_bench(
            bench,
            profile=args.bench,
            degree=args.degree,
            model_kind=args.model,
            robust=args.robust,
            intrinsics=intrinsics,
            session_dir=session,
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


def _check_validate(args: argparse.Namespace) -> dict:
    if args.save_frames and args.session is None:
        raise RetinaError("--save-frames keeps the frames in --session: give --session DIR")
    if args.mode == RADIOMETRIC and (args.session, args.report) != (None, None):
        raise RetinaError(f"--session and --report are for the geometric modes, not {RADIOMETRIC}")
    if args.radiometry is not None and args.mode != RADIOMETRIC:
        raise RetinaError(f"--radiometry is for --mode {RADIOMETRIC}")
    calibration = _calibration(args)
    radiometry = _radiometry(args, calibration)
    _check_run(args)
    if args.mode == RADIOMETRIC:
        return {"calibration": calibration, "radiometry": radiometry}
    return {"calibration": calibration}


def _progress(done: int, total: int, step: str) -> None:
    print(f"\rretina validate: {step} ({done}/{total})\033[K", end="", file=sys.stderr)


def _validate_radiometry(
    args: argparse.Namespace, calibration: Calibration, radiometry: Radiometry | None
) -> dict:
    live = sys.stderr.isatty()  # a progress line for a person, none in a script's log
    cancel = threading.Event()
    interrupt = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C: stop cleanly
    try:
        with closing(load_bench(args.bench, seed=args.seed)) as bench:
            run = validate_radiometry(
                bench,
                calibration,
                radiometry,
                args.points or 600,
                progress=_progress if live else None,
                cancel=cancel,
                allow_other_bench=args.allow_other_bench,
            )
    finally:
        signal.signal(signal.SIGINT, interrupt)
        if live:
            print(file=sys.stderr)
    warn("validate", run.warnings)
    stats = run.statistics
    result = {"mode": RADIOMETRIC}
    for curve in run.errors:  # nominal, then measured
        for kind in KINDS:
            figures = stats[curve][kind]
            result[f"{curve}_{kind}_count"] = figures["count"]
            result[f"{curve}_{kind}_rms_percent"] = figures["rms_percent"]
            result[f"{curve}_{kind}_p99_percent"] = figures["p99_percent"]
    result.update(
        common_scale="one factor per curve and kind, the median of measured/requested "
        "(the absolute throughput is not known)",
        flux_range=stats["flux_range"],
        aperture_camera_px=stats["aperture_camera_px"],
        seconds=stats["seconds"],
        warnings=run.warnings,
    )
    return result


def _run_validate(args: argparse.Namespace, **inputs) -> dict:
    if args.mode == RADIOMETRIC:
        return _validate_radiometry(args, **inputs)
    return _validate(args, **inputs)


def _validate(args: argparse.Namespace, calibration: Calibration) -> dict:
    with closing(load_bench(args.bench, seed=args.seed)) as bench:
        run = validate_bench(
            bench,
            calibration,
            args.mode,
            args.points or 2000,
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


def _check_drift(args: argparse.Namespace) -> dict:
    calibration = _calibration(args)
    temperature_c = calibration_temperature(calibration, args.calibration)
    parse_profile(args.bench, args.seed)
    if args.out:
        writable_file(args.out, "--out", (".json",))
    return {"calibration": calibration, "temperature_c": temperature_c}


def _drift(args: argparse.Namespace, calibration: Calibration, temperature_c: float) -> dict:
    # --out is rewritten after every sample (complete: false until the fit), held by this run
    settings = DriftSettings(args.samples, args.interval_s, args.mode, args.points)
    held = file_lock(args.out, "a drift run") if args.out else nullcontext()
    with held, closing(load_bench(args.bench, seed=args.seed)) as bench:
        warnings = check_calibration_bench(calibration, bench, args.allow_other_bench)
        warn("drift", warnings)

        def keep(samples: list[DriftSample]) -> None:
            if args.out:
                write_drift(args.out, drift_document(settings, calibration, samples, warnings))

        samples = monitor_drift(
            bench,
            calibration,
            args.samples,
            args.interval_s,
            wait=bench_wait(bench),
            mode=args.mode,
            n_points=args.points,
            allow_other_bench=args.allow_other_bench,
            on_sample=keep,
        )
        fit = fit_drift(samples, temperature_c)
        result = drift_document(settings, calibration, samples, warnings, fit)
        if args.out:
            write_drift(args.out, result)
            result["out"] = str(args.out)
    return result


def _read_image(path: Path) -> np.ndarray:
    """The image in `path` (TIFF by tifffile, other formats by OpenCV), or RetinaError."""
    import cv2

    if path.suffix.lower() in TIFF_SUFFIXES:
        import tifffile

        try:
            return tifffile.imread(path)
        except (tifffile.TiffFileError, ValueError, OSError) as error:
            raise RetinaError(f"{path} is not a readable TIFF image ({error})") from None
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RetinaError(f"{path} is not a readable image (PNG, TIFF, ...)")
    return image


def _check_image(path: Path, image: np.ndarray, calibration: Calibration, output: Path) -> None:
    """An image the remap takes, of the display's size, that the output format can hold."""
    width, height = calibration.screen.width, calibration.screen.height
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3, 4)):
        if image.shape[:2] != (height, width):
            raise RetinaError(
                f"{path} is {image.shape[1]}x{image.shape[0]} px but {width}x{height} px are "
                "expected: render the scene at the display's resolution"
            )
    else:
        raise RetinaError(
            f"{path} holds a {'x'.join(map(str, image.shape))} array, not one {width}x{height} px "
            "image of 1, 3 or 4 channels: render the scene at the display's resolution"
        )
    if image.dtype.name not in REMAP_DTYPES:
        raise RetinaError(
            f"{path} holds {image.dtype} pixels; the remap takes {', '.join(REMAP_DTYPES)}"
        )
    if output.suffix.lower() == ".png" and image.dtype.name not in PNG_DTYPES:
        raise RetinaError(f"a PNG holds 8- or 16-bit pixels, not {image.dtype}: write a .tif")


def _check_compensate(args: argparse.Namespace) -> dict:
    calibration = _calibration(args)
    radiometry = _radiometry(args, calibration)
    image = _read_image(readable_file(args.input, "IN_IMAGE"))
    writable_file(args.output, "OUT_IMAGE", OUT_SUFFIXES)
    _check_image(args.input, image, calibration, args.output)
    if radiometry is not None and (image.ndim != 2 or image.dtype.kind != "u"):
        raise RetinaError(
            f"{args.input} holds a {image.dtype} image of {'x'.join(map(str, image.shape))}; "
            "--radiometry shows one-channel display levels (8- or 16-bit grey): convert it"
        )
    if args.bench is not None:
        parse_profile(args.bench, args.seed)
    elif args.seed is not None or args.allow_other_bench:
        raise RetinaError("--seed and --allow-other-bench are for the --bench the image is for")
    return {"calibration": calibration, "image": image, "radiometry": radiometry}


def _nominal_gamma(args: argparse.Namespace, radiometry: Radiometry) -> float:
    gamma = radiometry.statistics.get("nominal_gamma")
    if not isinstance(gamma, int | float) or not 0 < gamma < 10:
        raise RetinaError(
            f"{args.radiometry} records no nominal gamma (statistics.nominal_gamma): measure "
            "the radiometry again (`retina radiometry`)"
        )
    return float(gamma)


def _write_image(path: Path, image: np.ndarray) -> None:
    import cv2

    with atomic_path(path) as temporary:
        if path.suffix.lower() in TIFF_SUFFIXES:
            import tifffile

            tifffile.imwrite(temporary, image)
        elif not cv2.imwrite(str(temporary), image):
            raise RetinaError(f"cannot write {path}: use a .png or .tif name")


def _compensate(
    args: argparse.Namespace,
    calibration: Calibration,
    image: np.ndarray,
    radiometry: Radiometry | None,
) -> dict:
    from retina_gui.core.compensation.pixelic import PixelicCompensator
    from retina_gui.core.compensation.radiometric import RadiometricCompensator

    warnings = []
    if args.bench is not None:  # the image is for this bench: its calibration must be this one's
        with closing(load_bench(args.bench, seed=args.seed)) as bench:
            warnings = check_calibration_bench(calibration, bench, args.allow_other_bench)
            if radiometry is not None:
                warnings += check_radiometry_bench(radiometry, bench)
        warn("compensate", warnings)
    if radiometry is None:
        compensated = PixelicCompensator(calibration).apply(image)
    else:  # the image's levels read through the nominal gamma the radiometry was measured beside
        nominal = RadiometricCurve(_nominal_gamma(args, radiometry), radiometry.response.bit_depth)
        compensated = RadiometricCompensator(calibration, radiometry, nominal).apply(image)
    _write_image(args.output, compensated)
    return {
        "input": str(args.input),
        "output": str(args.output),
        "width": int(compensated.shape[1]),
        "height": int(compensated.shape[0]),
        "dtype": str(compensated.dtype),
        "radiometry": None if args.radiometry is None else str(args.radiometry),
        "warnings": warnings,
    }
