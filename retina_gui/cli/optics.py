"""`retina paraxial`, `retina feasibility` and `retina envelope`: the facility's optics design."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from retina_gui.cli import add_json_flag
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

# (option, FacilityLimits field, help): one table for the parser and for reading the arguments
LIMIT_OPTIONS = (
    ("--screen-height", "screen_height_mm", "screen short side"),
    ("--relay-radius", "relay_radius_mm", "relay lens radius R_r"),
    ("--collimator-radius", "collimator_radius_mm", "collimator lens radius R_c"),
    ("--pupil", "pupil_mm", "camera pupil diameter d_cam"),
    ("--rail-max", "rail_max_mm", "maximum screen-to-collimator length"),
    ("--min-gap", "min_gap_mm", "minimum gap between stages"),
)


def _add_limits(parser: argparse.ArgumentParser, pupil: bool = True) -> None:
    group = parser.add_argument_group("facility limits (mm)")
    for option, field, text in LIMIT_OPTIONS:
        if field == "pupil_mm" and not pupil:
            continue
        group.add_argument(
            option,
            dest=field,
            type=float,
            default=getattr(DEFAULT_LIMITS, field),
            metavar="MM",
            help=f"{text} (default %(default)s)",
        )


def _limits(args: argparse.Namespace) -> FacilityLimits:
    """The limits given on the command line; those a command has no option for keep defaults."""
    return FacilityLimits(
        **{
            field: getattr(args, field, getattr(DEFAULT_LIMITS, field))
            for _, field, _ in LIMIT_OPTIONS
        }
    )


def _axis(name: str, low: float, high: float, count: int) -> np.ndarray:
    if not (count >= 2 and 0 < low < high):
        raise RetinaError(
            f"{name} grid needs 0 < min < max and at least 2 samples, got {low}..{high} x {count}"
        )
    return np.linspace(low, high, count)


def _design(text: str) -> tuple[float, float]:
    try:
        f_r, f_c = (float(part) for part in text.split(","))
    except ValueError as error:
        raise RetinaError(f"--design takes FR,FC in mm (e.g. 82.8,86.8), got {text!r}") from error
    return f_r, f_c


def run_paraxial(args: argparse.Namespace) -> dict:
    """Layout, extremal rays and broken constraints of one design at one FoV."""
    design = evaluate_design(args.relay_focal, args.collimator_focal, args.fov, _limits(args))
    layout, rays = design.layout, design.rays
    return {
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


def run_feasibility(args: argparse.Namespace) -> dict:
    """Class map over an (f_r, f_c) grid, written as .npz (and optionally PNG)."""
    limits = _limits(args)
    fovs = fov_range_deg(args.fov_min, args.fov_max, args.fov_step)
    design = _design(args.design) if args.design else None
    grid = feasibility_map(
        _axis("relay focal", args.fr_min, args.fr_max, args.n),
        _axis("collimator focal", args.fc_min, args.fc_max, args.n),
        fovs,
        limits,
    )
    grid.save(args.out)
    result = {"counts": grid.counts(), "fov_samples": int(fovs.size), "out": str(args.out)}
    if design is not None:
        code = evaluate_design(*design, fovs, limits).violations.any().classes()
        result["design_class"] = DesignClass(int(code)).label
    if args.png:
        result["png"] = str(feasibility_png(grid, args.png, design))
    return result


def run_envelope(args: argparse.Namespace) -> dict:
    """Camera envelope of a design over (camera focal length, sensor diagonal), as .npz/PNG."""
    limits = _limits(args)
    focal = _axis("camera focal", args.focal_min, args.focal_max, args.focal_n)
    diagonal = _axis("sensor diagonal", args.diag_min, args.diag_max, args.diag_n)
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
    parser.add_argument("--relay-focal", type=float, required=True, metavar="MM")
    parser.add_argument("--collimator-focal", type=float, required=True, metavar="MM")
    parser.add_argument(
        "--fov", type=float, required=True, metavar="DEG", help="camera full-cone FoV in degrees"
    )
    _add_limits(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run_paraxial)

    parser = subparsers.add_parser("feasibility", help="(f_r, f_c) feasibility map")
    grid = parser.add_argument_group("grid")
    grid.add_argument("--fr-min", type=float, default=20.0, metavar="MM")
    grid.add_argument("--fr-max", type=float, default=200.0, metavar="MM")
    grid.add_argument("--fc-min", type=float, default=20.0, metavar="MM")
    grid.add_argument("--fc-max", type=float, default=200.0, metavar="MM")
    grid.add_argument("--n", type=int, default=181, help="samples per axis (default %(default)s)")
    grid.add_argument("--fov-min", type=float, default=4.0, metavar="DEG")
    grid.add_argument("--fov-max", type=float, default=22.0, metavar="DEG")
    grid.add_argument("--fov-step", type=float, default=0.25, metavar="DEG")
    _add_limits(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.npz")
    parser.add_argument("--png", type=Path, metavar="FILE", help="also draw the map")
    parser.add_argument("--design", metavar="FR,FC", help="mark and classify this design (mm)")
    add_json_flag(parser)
    parser.set_defaults(func=run_feasibility)

    parser = subparsers.add_parser("envelope", help="cameras a design accommodates")
    parser.add_argument("--relay-focal", type=float, required=True, metavar="MM")
    parser.add_argument("--collimator-focal", type=float, required=True, metavar="MM")
    parser.add_argument("--fnum", type=float, default=2.8, help="camera F# (default %(default)s)")
    grid = parser.add_argument_group("grid")
    grid.add_argument("--focal-min", type=float, default=5.0, metavar="MM")
    grid.add_argument("--focal-max", type=float, default=100.0, metavar="MM")
    grid.add_argument("--focal-n", type=int, default=96)
    grid.add_argument("--diag-min", type=float, default=2.0, metavar="MM")
    grid.add_argument("--diag-max", type=float, default=20.0, metavar="MM")
    grid.add_argument("--diag-n", type=int, default=91)
    _add_limits(parser, pupil=False)
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.npz")
    parser.add_argument("--png", type=Path, metavar="FILE", help="also draw the envelope")
    add_json_flag(parser)
    parser.set_defaults(func=run_envelope)
