"""`retina paraxial`, `retina feasibility` and `retina envelope`: the facility's optics design."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hardware.base import HardwareError
from hardware.coverage import (
    BUDGET,
    UNCENTRED,
    margin_mm,
    paraxial_coverage,
    tolerance_margin_mm,
)
from retina_gui.cli import add_json_flag
from retina_gui.cli.arguments import (
    MAX_LENGTH_MM,
    angle,
    f_number,
    integer,
    pathname,
    real,
    writable_file,
)
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.envelope import camera_envelope, sensor_focal_ranges_mm
from retina_gui.core.preliminary.feasibility import (
    DEFAULT_LIMITS,
    DesignClass,
    FacilityLimits,
    class_counts,
    evaluate_design,
    feasibility_map,
    fov_range_deg,
)
from retina_gui.core.preliminary.figures import envelope_png, feasibility_png
from retina_gui.core.preliminary.paraxial import magnification

# (option, FacilityLimits field, help): one table for the parser and for reading the arguments
LIMIT_OPTIONS = (
    ("--screen-height", "screen_height_mm", "screen short side"),
    ("--relay-radius", "relay_radius_mm", "relay lens radius R_r"),
    ("--collimator-radius", "collimator_radius_mm", "collimator lens radius R_c"),
    ("--pupil", "pupil_mm", "camera pupil diameter d_cam"),
    ("--rail-max", "rail_max_mm", "maximum screen-to-collimator length"),
    ("--min-gap", "min_gap_mm", "minimum gap between stages"),
)
MAX_CELLS = 1_000_000  # grid points of a map or an envelope held in memory at once
MAX_SAMPLES = 1000  # per axis of the square (f_r, f_c) map
MAX_FOV_SAMPLES = 1000


def _add_limits(parser: argparse.ArgumentParser, pupil: bool = True) -> None:
    group = parser.add_argument_group("facility limits (mm)")
    for option, field, text in LIMIT_OPTIONS:
        if field == "pupil_mm" and not pupil:
            continue
        group.add_argument(
            option,
            dest=field,
            type=real(field),
            default=getattr(DEFAULT_LIMITS, field),
            metavar="MM",
            help=f"{text} (default %(default)s)",
        )


def _add_focal_lengths(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--relay-focal", type=real("relay focal length"), required=True, metavar="MM"
    )
    parser.add_argument(
        "--collimator-focal", type=real("collimator focal length"), required=True, metavar="MM"
    )


def _limits(args: argparse.Namespace) -> FacilityLimits:
    """The limits given on the command line; those a command has no option for keep defaults."""
    return FacilityLimits(
        **{
            field: getattr(args, field, getattr(DEFAULT_LIMITS, field))
            for _, field, _ in LIMIT_OPTIONS
        }
    )


def _samples(what: str, most: int) -> Callable[[str], int]:
    return integer(
        what, 2, most, f"at least 2 samples; at most {most}: the grid must fit in memory"
    )


def _axis(name: str, low: float, high: float, count: int) -> np.ndarray:
    if not low < high:
        raise RetinaError(f"{name} grid needs min < max, got {low:g}..{high:g}")
    return np.linspace(low, high, count)


def _design(text: str) -> tuple[float, float]:
    try:
        f_r, f_c = (float(part) for part in text.split(","))
    except ValueError:
        f_r = f_c = np.nan
    if not all(np.isfinite(f) and 0 < f <= MAX_LENGTH_MM for f in (f_r, f_c)):
        raise RetinaError(
            f"--design takes FR,FC in mm, two focal lengths above 0 and up to "
            f"{MAX_LENGTH_MM:g} mm (e.g. 82.8,86.8), got {text!r}"
        )
    return f_r, f_c


def _fovs(args: argparse.Namespace) -> np.ndarray:
    """The FoV samples, refused when there would be more than MAX_FOV_SAMPLES."""
    if (args.fov_max - args.fov_min) / args.fov_step >= MAX_FOV_SAMPLES:
        raise RetinaError(
            f"--fov-step {args.fov_step:g} gives more than {MAX_FOV_SAMPLES} FoV samples from "
            f"{args.fov_min:g} to {args.fov_max:g} deg: take a larger step"
        )
    return fov_range_deg(args.fov_min, args.fov_max, args.fov_step)


def check_feasibility(args: argparse.Namespace) -> dict:
    """The grid, the FoV samples, the design and the outputs, before the map is computed."""
    inputs = {
        "relay": _axis("relay focal", args.fr_min, args.fr_max, args.n),
        "collimator": _axis("collimator focal", args.fc_min, args.fc_max, args.n),
        "fovs": _fovs(args),
        "design": None if args.design is None else _design(args.design),
    }
    writable_file(args.out, "--out", (".npz",))
    if args.png:
        writable_file(args.png, "--png", (".png",))
    return inputs


def check_envelope(args: argparse.Namespace) -> dict:
    """The grid and the outputs, before the envelope is computed."""
    if args.focal_n * args.diag_n > MAX_CELLS:
        raise RetinaError(
            f"--focal-n {args.focal_n} x --diag-n {args.diag_n} cameras do not fit in memory: "
            f"at most {MAX_CELLS}"
        )
    inputs = {
        "focal": _axis("camera focal", args.focal_min, args.focal_max, args.focal_n),
        "diagonal": _axis("sensor diagonal", args.diag_min, args.diag_max, args.diag_n),
    }
    writable_file(args.out, "--out", (".npz",))
    if args.png:
        writable_file(args.png, "--png", (".png",))
    return inputs


def coverage_margin(text: str) -> str:
    """--margin: "budget", "uncentred", mm, or a share of the screen's short side ("5%")."""
    value = text.strip()
    if value not in (BUDGET, UNCENTRED):
        number = value[:-1] if value.endswith("%") else value
        try:
            if not float(number) >= 0:
                raise ValueError
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--margin must be 'budget', 'uncentred', mm >= 0 or a % of the screen's short "
                f"side, got {text!r}"
            ) from None
    return value


def run_paraxial(args: argparse.Namespace) -> dict:
    """Layout, extremal rays and broken constraints of one design at one FoV, the screen's
    image overfilling the sensor by `--margin`, and the sensor coverage it reaches."""
    limits = _limits(args)
    height = limits.screen_height_mm
    exact = magnification(args.collimator_focal, args.fov, height)
    try:
        centred = args.margin != UNCENTRED
        budget = tolerance_margin_mm(
            args.collimator_focal, exact, height, args.sensor_aspect, centred=centred
        )
        margin = margin_mm(budget if args.margin in (BUDGET, UNCENTRED) else args.margin, height)
    except HardwareError as error:
        raise RetinaError(str(error)) from None
    filled = height - 2.0 * margin
    limits = replace(limits, screen_height_mm=filled)
    design = evaluate_design(args.relay_focal, args.collimator_focal, args.fov, limits)
    layout, rays = design.layout, design.rays
    # the sensor's short side sees the filled height; under the budget's worst case it shifts
    coverage = paraxial_coverage((None, height), (None, filled), 1.0, budget)
    return {
        "coverage_margin_mm": margin,
        "tolerance_margin_mm": budget,
        "sensor_coverage_under_tolerances": coverage,
        "magnification": float(layout.magnification),
        "screen_to_relay_mm": float(layout.screen_to_relay_mm),
        "relay_to_image_mm": float(layout.relay_to_image_mm),
        "image_to_collimator_mm": float(layout.image_to_collimator_mm),
        "screen_to_collimator_mm": float(layout.screen_to_collimator_mm),
        "camera_distance_mm": float(rays.camera_distance_mm),
        "relay_ray_height_mm": float(rays.relay_ray_height_mm),
        "collimator_ray_height_mm": float(rays.collimator_ray_height_mm),
        "lens_usage_pct": float(rays.lens_usage_pct),
        "violations": design.violations.names(),
    }


def run_feasibility(
    args: argparse.Namespace,
    relay: np.ndarray,
    collimator: np.ndarray,
    fovs: np.ndarray,
    design: tuple[float, float] | None,
) -> dict:
    """Class map over an (f_r, f_c) grid, written as .npz (and optionally PNG)."""
    limits = _limits(args)
    grid = feasibility_map(relay, collimator, fovs, limits)
    grid.save(args.out)
    result = {"counts": grid.counts(), "fov_samples": int(fovs.size), "out": str(args.out)}
    if design is not None:
        code = evaluate_design(*design, fovs, limits).violations.any().classes()
        result["design_class"] = DesignClass(int(code)).label
    if args.png:
        result["png"] = str(feasibility_png(grid, args.png, design))
    return result


def run_envelope(args: argparse.Namespace, focal: np.ndarray, diagonal: np.ndarray) -> dict:
    """Camera envelope of a design over (camera focal length, sensor diagonal), as .npz/PNG."""
    limits = _limits(args)
    envelope = camera_envelope(
        args.relay_focal, args.collimator_focal, focal, diagonal, args.fnum, limits
    )
    envelope.save(args.out)
    served = envelope.classes == DesignClass.FEASIBLE
    result = {
        "counts": class_counts(envelope.classes),
        "served_fov_deg": (
            [float(envelope.fov_deg[served].min()), float(envelope.fov_deg[served].max())]
            if served.any()
            else None
        ),
        "served_lens_usage_pct": (
            [
                float(envelope.lens_usage_pct[served].min()),
                float(envelope.lens_usage_pct[served].max()),
            ]
            if served.any()
            else None
        ),
        "sensor_focal_ranges_mm": {
            name: list(span) if span else None
            for name, span in sensor_focal_ranges_mm(
                args.relay_focal, args.collimator_focal, focal, args.fnum, limits
            ).items()
        },
        "out": str(args.out),
    }
    if args.png:
        result["png"] = str(envelope_png(envelope, args.png))
    return result


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the three optics commands to the `retina` parser."""
    parser = subparsers.add_parser("paraxial", help="layout and vignetting of one design at a FoV")
    _add_focal_lengths(parser)
    parser.add_argument(
        "--fov",
        type=angle("field of view"),
        required=True,
        metavar="DEG",
        help="camera full-cone FoV in degrees",
    )
    parser.add_argument(
        "--margin",
        type=coverage_margin,
        default="budget",
        metavar="MM|N%|budget|uncentred",
        help="mm the screen's image overfills the sensor by on each side (default: what centring "
        "the screen leaves under the mounting tolerance budget; uncentred: the budget's worst "
        "case)",
    )
    parser.add_argument(
        "--sensor-aspect",
        type=real("sensor aspect ratio"),
        default=4 / 3,
        metavar="W/H",
        help="sensor width over height, for the budget's rotation term (default 4:3)",
    )
    _add_limits(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run_paraxial)

    parser = subparsers.add_parser("feasibility", help="(f_r, f_c) feasibility map")
    grid = parser.add_argument_group("grid")
    for option, default in (("--fr-min", 20.0), ("--fr-max", 200.0)):
        grid.add_argument(option, type=real("relay focal length"), default=default, metavar="MM")
    for option, default in (("--fc-min", 20.0), ("--fc-max", 200.0)):
        grid.add_argument(
            option, type=real("collimator focal length"), default=default, metavar="MM"
        )
    grid.add_argument(
        "--n",
        type=_samples("samples per axis", MAX_SAMPLES),
        default=181,
        help=f"samples per axis, 2 to {MAX_SAMPLES} (default %(default)s)",
    )
    for option, default in (("--fov-min", 4.0), ("--fov-max", 22.0)):
        grid.add_argument(option, type=angle("field of view"), default=default, metavar="DEG")
    grid.add_argument(
        "--fov-step",
        type=real("the FoV step", 0.0, 180.0, unit="degrees"),
        default=0.25,
        metavar="DEG",
        help=f"at most {MAX_FOV_SAMPLES} FoV samples in all (default %(default)s)",
    )
    _add_limits(parser)
    parser.add_argument("--out", type=pathname, required=True, metavar="FILE.npz")
    parser.add_argument("--png", type=pathname, metavar="FILE.png", help="also draw the map")
    parser.add_argument("--design", metavar="FR,FC", help="mark and classify this design (mm)")
    add_json_flag(parser)
    parser.set_defaults(func=run_feasibility, check=check_feasibility)

    parser = subparsers.add_parser("envelope", help="cameras a design accommodates")
    _add_focal_lengths(parser)
    parser.add_argument(
        "--fnum",
        type=f_number,
        default=2.8,
        help="camera F# (default %(default)s)",
    )
    grid = parser.add_argument_group("grid")
    grid.add_argument("--focal-min", type=real("camera focal length"), default=5.0, metavar="MM")
    grid.add_argument("--focal-max", type=real("camera focal length"), default=100.0, metavar="MM")
    grid.add_argument(
        "--focal-n", type=_samples("focal length samples", MAX_CELLS // 2), default=96, metavar="N"
    )
    grid.add_argument("--diag-min", type=real("sensor diagonal"), default=2.0, metavar="MM")
    grid.add_argument("--diag-max", type=real("sensor diagonal"), default=20.0, metavar="MM")
    grid.add_argument(
        "--diag-n",
        type=_samples("diagonal samples", MAX_CELLS // 2),
        default=91,
        metavar="N",
        help=f"--focal-n x --diag-n is at most {MAX_CELLS}",
    )
    _add_limits(parser, pupil=False)
    parser.add_argument("--out", type=pathname, required=True, metavar="FILE.npz")
    parser.add_argument("--png", type=pathname, metavar="FILE.png", help="also draw the envelope")
    add_json_flag(parser)
    parser.set_defaults(func=run_envelope, check=check_envelope)
