"""`retina bench` (profiles, USB devices, self-test, power meter, display-to-camera latency,
centring the screen) and `retina sim` (the twin's truth)."""

from __future__ import annotations

import argparse
import csv
import io
import signal
import sys
import threading
from contextlib import closing
from pathlib import Path

import numpy as np

from hardware.base import CENTRING_ROLES, Bench, ProfileError
from hardware.config import read_text, shipped_names
from hardware.latency import DEFAULT_TRIALS, measure_latency
from hardware.profile import load_bench, parse_profile
from hardware.selftest import run_selftest
from retina_gui.cli import add_bench_flags, add_json_flag
from retina_gui.cli.arguments import (
    integer,
    pathname,
    readable_file,
    real,
    seed,
    writable_file,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import atomic_path, write_text_atomic


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="bench profiles, USB devices and self-test")
    actions = bench.add_subparsers(dest="action", required=True, metavar="ACTION")
    selftest = actions.add_parser("selftest", help="exercise every device of a profile")
    add_bench_flags(selftest)
    add_json_flag(selftest)
    selftest.set_defaults(func=_selftest)
    check = actions.add_parser("check", help="read and check a profile without opening devices")
    check.add_argument("--bench", default="sim", help="profile name or .toml path")
    add_json_flag(check)
    check.set_defaults(func=_profile_summary)
    listing = actions.add_parser("list", help="shipped profiles, camera presets, USB devices")
    add_json_flag(listing)
    listing.set_defaults(func=_list)
    _register_radiometer(actions)
    _register_latency(actions)
    centre = actions.add_parser(
        "centre", help="centre the screen's image on the sensor with the screen mount's axes"
    )
    add_bench_flags(centre)
    centre.add_argument(
        "--write-profile",
        type=pathname,
        default=None,
        metavar="FILE.toml",
        help="write a copy of the profile whose screen mount starts where centring left it",
    )
    add_json_flag(centre)
    centre.set_defaults(func=_centre, check=_check_centre)

    sim = subparsers.add_parser("sim", help="the simulated bench's truth (for grading)")
    sim_actions = sim.add_subparsers(dest="action", required=True, metavar="ACTION")
    truth = sim_actions.add_parser("truth", help="true camera pixels of screen pixels")
    truth.add_argument("--bench", default="sim", help="simulated profile name or .toml path")
    which = truth.add_mutually_exclusive_group(required=True)
    which.add_argument("--seed", type=seed, help="the bench's seed")
    which.add_argument(
        "--nominal",
        action="store_true",
        help="the twin without hidden errors: its map is the nominal design's",
    )
    truth.add_argument(
        "--points", type=pathname, required=True, help="CSV with columns x,y (screen)"
    )
    truth.add_argument(
        "--out",
        type=pathname,
        required=True,
        metavar="FILE.csv",
        help="CSV written with columns x,y",
    )
    add_json_flag(truth)
    truth.set_defaults(func=_truth, check=_check_truth)


def _register_latency(actions: argparse._SubParsersAction) -> None:
    latency = actions.add_parser(
        "latency", help="delay from showing a frame to the first camera frame holding only it"
    )
    add_bench_flags(latency)
    latency.add_argument(
        "--trials",
        type=integer("--trials", 2, 10000),
        default=DEFAULT_TRIALS,
        help=f"blinks of the marker (default {DEFAULT_TRIALS})",
    )
    add_json_flag(latency)
    latency.set_defaults(func=_latency, check=_check_latency)


def _check_latency(args: argparse.Namespace) -> dict:
    """The profile, read and checked (no device opened)."""
    parse_profile(args.bench, args.seed)
    return {}


def _latency_progress(done: int, total: int) -> None:
    """A line on stderr each time another tenth of the trials is done."""
    if done * 10 // total > (done - 1) * 10 // total:
        print(f"latency: {done}/{total} trials", file=sys.stderr)


def _latency(args: argparse.Namespace) -> dict:
    cancel = threading.Event()
    interrupt = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C: stop cleanly
    try:
        with closing(load_bench(args.bench, seed=args.seed)) as bench:
            report = measure_latency(bench, args.trials, _latency_progress, cancel)
    finally:
        signal.signal(signal.SIGINT, interrupt)
    profile_ms = None if bench.settle_s is None else bench.settle_s * 1e3
    return {
        "bench": bench.name,
        **report.as_dict(),
        "profile_settle_ms": "auto" if profile_ms is None else profile_ms,
        "advice": f"[display] settle_ms = {report.settle_s * 1e3:g} in the profile uses this "
        '(or leave it "auto": measured once per run)',
    }


def _check_centre(args: argparse.Namespace) -> dict:
    """The profile, read and checked (no device opened), and the profile copy writable."""
    parse_profile(args.bench, args.seed)
    if args.write_profile is not None:
        writable_file(args.write_profile, "--write-profile", (".toml",))
    return {}


def profile_with_keys(text: str, path: str, table: str, values: dict[str, str]) -> str:
    """The profile's text with these keys of [table] set (their lines replaced, or added under
    its header), each value as TOML text."""
    lines = text.splitlines(keepends=True)
    header = f"[{table}]"
    start = next((i for i, line in enumerate(lines) if line.strip() == header), None)
    if start is None:
        settings = ", ".join(f"{key} = {value}" for key, value in values.items())
        raise RetinaError(f"{path} has no {header} table to write {settings} into; set it by hand")
    end = next(
        (i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")),
        len(lines),
    )
    kept = [line for line in lines[start + 1 : end] if line.split("=")[0].strip() not in values]
    lines[start + 1 : end] = [*(f"{key} = {value}\n" for key, value in values.items()), *kept]
    return "".join(lines)


def centred_profile(bench: Bench, mount_mm: dict[str, float]) -> str:
    """The bench's profile with its screen mount where centring left it; a simulated bench's
    seed pinned too (the positions centre that twin only)."""
    path = bench.profile_path
    text = read_text(Path(path), "bench profile", ProfileError)
    for role, value in mount_mm.items():
        text = profile_with_keys(text, path, f"stages.{role}", {"position_mm": f"{value:.4f}"})
    if bench.settings.get("simulated"):
        text = profile_with_keys(text, path, "sim", {"seed": str(bench.settings["seed"])})
    return text


def _centre(args: argparse.Namespace) -> dict:
    """Measure and move the screen mount until the image is centred; where the mount ends."""
    from retina_gui.core.calibration.projection import screen_camera_for_bench
    from retina_gui.core.centring import CENTRED_MM, centre_screen

    cancel = threading.Event()
    interrupt = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C: stop cleanly
    try:
        with closing(load_bench(args.bench, seed=args.seed)) as bench:
            steps = centre_screen(bench, screen_camera_for_bench(bench), cancel=cancel)
            mount = {role: float(bench.stages[role].position_mm) for role in CENTRING_ROLES}
            centred = centred_profile(bench, mount) if args.write_profile is not None else ""
    finally:
        signal.signal(signal.SIGINT, interrupt)
    last = steps[-1]
    written = None
    if args.write_profile is not None:
        write_text_atomic(args.write_profile, centred)
        written = str(args.write_profile)
    return {
        "bench": bench.name,
        "mount_mm": mount,
        "profile_written": written,
        "spare_before_mm": steps[0].spare_mm,
        "spare_mm": last.spare_mm,
        "centred": last.move_norm_mm <= CENTRED_MM,
        "steps": [step.as_dict() for step in steps],
        "advice": "the screen mount stays where it was set: its profile gives these positions as "
        "position_mm of [stages.screen_x] and [stages.screen_y] (--write-profile writes such a "
        "copy; a simulated bench opened from it starts centred)",
    }


def _register_radiometer(actions: argparse._SubParsersAction) -> None:
    radiometer = actions.add_parser(
        "radiometer", help="a display pixel's irradiance at the camera pupil (power meter)"
    )
    add_bench_flags(radiometer)
    radiometer.add_argument(
        "--wavelength",
        type=real("--wavelength", 185.0, 25000.0, open_low=False, unit=" nm"),
        default=None,
        metavar="NM",
        help="the wavelength the meter corrects its sensor for (default: the profile's)",
    )
    add_json_flag(radiometer)
    radiometer.set_defaults(func=_radiometer, check=_check_radiometer)


def _check_radiometer(args: argparse.Namespace) -> dict:
    """A profile with a [radiometer] (no device opened)."""
    if "radiometer" not in parse_profile(args.bench, args.seed).ctx.drivers:
        raise ProfileError(
            f"--bench {args.bench} has no power meter: add a [radiometer] table to the profile "
            '(driver = "pm100" for a Thorlabs PM100 at the camera pupil)'
        )
    return {}


def _radiometer(args: argparse.Namespace) -> dict:
    """Dark screen and a flat full-scale patch read by the profile's power meter."""
    from retina_gui.core.hil.pupil_irradiance import V0_W_M2, measure_pupil_irradiance

    bench = load_bench(args.bench, seed=args.seed)
    try:
        meter = bench.radiometer
        if args.wavelength is not None:
            meter.set_wavelength(args.wavelength)
        pupil = measure_pupil_irradiance(bench)
    finally:
        bench.close()
    return {
        "bench": bench.name,
        "radiometer": meter.name,
        "wavelength_nm": pupil.wavelength_nm,
        "aperture_mm": pupil.aperture_mm,
        "patch": {"side_px": pupil.patch_px, "dn": pupil.dn, "brightness": pupil.brightness},
        "w_m2_per_pixel": pupil.w_m2_per_pixel,
        "relative_spread": pupil.relative_spread,
        # the flux a V = 0 star needs on the display (1: one pixel at full scale)
        "v0_display_flux": float(pupil.display_flux(V0_W_M2)),
    }


def _profile_summary(args: argparse.Namespace) -> dict:
    return parse_profile(args.bench).summary()


def _selftest(args: argparse.Namespace) -> dict:
    return run_selftest(args.bench, seed=args.seed)


def _list(args: argparse.Namespace) -> dict:
    from hardware.drivers.usb_discovery import list_usb_devices

    return {
        "profiles": shipped_names("benches"),
        "cameras": shipped_names("cameras"),
        "usb_devices": [device.as_dict() for device in list_usb_devices()],
    }


def read_points(path: Path) -> np.ndarray:
    """The x,y screen points of a CSV file (a header with columns x and y), checked: UTF-8,
    bounded in size, every row two finite numbers."""
    text = read_text(path, "points CSV", ProfileError)
    try:
        rows = list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise ProfileError(f"{path}: not a CSV file ({error}); fix the file") from None
    if not rows or not {"x", "y"} <= set(rows[0]):
        raise ProfileError(f"{path}: needs a header with columns x,y and at least one row")
    points = np.empty((len(rows), 2))
    for line, row in enumerate(rows, start=2):
        try:
            points[line - 2] = float(row["x"]), float(row["y"])
        except (TypeError, ValueError):
            raise ProfileError(
                f"{path}, line {line}: x and y must be numbers, got {row.get('x')!r}, "
                f"{row.get('y')!r}; fix the file"
            ) from None
    if not np.isfinite(points).all():
        raise ProfileError(f"{path}: x and y must be finite numbers; fix the file")
    return points


def _check_truth(args: argparse.Namespace) -> dict:
    """The points, a simulated profile (no device opened) and the output."""
    screen = read_points(readable_file(args.points, "--points"))
    if parse_profile(args.bench, args.seed, nominal=args.nominal).ctx.sim is None:
        raise ProfileError(
            f"--bench {args.bench} is not a simulated bench: only the twin has a truth"
        )
    writable_file(args.out, "--out", (".csv",))
    return {"screen": screen}


def _truth(args: argparse.Namespace, screen: np.ndarray) -> dict:
    from hardware.sim import truth

    bench = load_bench(args.bench, seed=args.seed, nominal=args.nominal)
    try:
        camera = truth.screen_to_camera(bench, screen)
    finally:
        bench.close()
    with atomic_path(args.out) as temporary, temporary.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(["x", "y"])
        writer.writerows(camera.round(6).tolist())
    return {
        "bench": bench.name,
        "seed": args.seed,
        "nominal": args.nominal,
        "points": len(screen),
        "out": str(args.out),
    }
