"""`retina spot` and `retina design-search`: real-ray spot diagrams, low-aberration search."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from retina_gui.cli import add_json_flag
from retina_gui.core.design.analysis import (
    FRAUNHOFER_NM,
    ObjectSpec,
    back_focal_mm,
    distortion_pct,
    effective_focal_mm,
    field_curvature,
    paraxial_image_z,
    spot_diagram,
)
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    CAMERA_PLACEMENTS,
    FOCUS_CRITERIA,
    build_facility,
    focus_facility,
    load_design,
    save_design,
    spot_png,
    spot_table,
)
from retina_gui.core.design.search import SearchSpace, design_search
from retina_gui.core.design.tracer import collimated_stack
from retina_gui.core.errors import RetinaError


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise RetinaError(f"{what} must be comma-separated numbers, got {text!r}") from None


def _range(text: str, what: str) -> tuple[int, int]:
    low, _, high = text.partition("-")
    try:
        return int(low), int(high or low)
    except ValueError:
        raise RetinaError(f"{what} must read N or N-M (e.g. 1-3), got {text!r}") from None


def _stack_spot(args: argparse.Namespace) -> dict:
    catalog = load_catalog(args.lens_file or ())
    lenses = [catalog.get(p) for p in args.lens.split(",") if p.strip()]
    gaps = _floats(args.gaps, "--gaps") if args.gaps else []
    if args.epd is None or args.fields is None:
        raise RetinaError("a lens-stack spot needs --epd MM and --fields DEG,...")
    system = collimated_stack(lenses, gaps, args.epd)
    wavelengths = _floats(args.wavelengths, "--wavelengths")
    obj = ObjectSpec(tuple(_floats(args.fields, "--fields")))
    paraxial_z = paraxial_image_z(system)
    focus = args.focus or "paraxial"
    spots = spot_diagram(system, obj, paraxial_z, wavelengths, args.rings, focus=focus)
    image_z = spots.image_z_mm
    tangential, sagittal = field_curvature(system, obj, image_z)
    return {
        "lenses": [lens.part for lens in lenses],
        "efl_mm": effective_focal_mm(system),
        "bfl_mm": back_focal_mm(system),
        "focus": focus,
        "image_from_last_vertex_mm": image_z - system.surfaces[-1].z_mm,
        "fields_deg": list(obj.fields),
        "wavelengths_nm": wavelengths,
        "rms_um": spots.rms_um().tolist(),
        "polychromatic_rms_um": spots.polychromatic_rms_um().tolist(),
        "distortion_pct": distortion_pct(system, obj, image_z).tolist(),
        "tangential_focus_mm": tangential.tolist(),
        "sagittal_focus_mm": sagittal.tolist(),
        "vignetted_fraction": spots.vignetted_fraction().tolist(),
    }


def _facility_spot(args: argparse.Namespace) -> dict:
    if args.objective is None or args.fnum is None:
        raise RetinaError("a facility spot needs --objective MM and --fnum N with --design")
    design = load_design(args.design)
    catalog = load_catalog(args.lens_file or ())
    focus = args.focus or "best"
    if focus == "best":
        model = focus_facility(
            design,
            args.objective,
            args.fnum,
            catalog,
            camera=args.camera,
            criterion=args.criterion,
        )
    elif args.camera != "vignetting" or args.criterion != "sum":
        raise RetinaError("--camera best and --criterion worst fit the placement: add --focus best")
    else:
        model = build_facility(design, args.objective, args.fnum, catalog)
    result = {
        "design": design.name,
        "focus": focus,
        "objective_mm": model.objective_mm,
        "fnum": model.fnum,
        "fov_deg": model.fov_deg,
        "relay_focal_mm": model.relay_focal_mm,
        "collimator_focal_mm": model.collimator_focal_mm,
        "magnification": model.magnification,
        "screen_shift_mm": model.screen_shift_mm,
        "relay_z_mm": model.relay_z_mm,
        "collimator_z_mm": model.collimator_z_mm,
        "camera_z_mm": model.camera_z_mm,
        "camera_shift_mm": model.camera_shift_mm,
        "rows": spot_table(model, rings=args.rings),
    }
    if args.png:
        spot_png(model, args.png, rings=args.rings)
        result["png"] = args.png
    return result


def run_spot(args: argparse.Namespace) -> dict:
    if (args.lens is None) == (args.design is None):
        raise RetinaError("give either --lens PART[,PART...] or --design FILE.toml")
    return _stack_spot(args) if args.lens else _facility_spot(args)


def search_progress(start: float, step: float = 0.05, every_s: float = 30.0):
    """A design-search progress callback writing a line to stderr every `step` of the estimated
    work, and at least every `every_s` seconds while it runs (a refinement takes minutes)."""
    reported = {"fraction": -1.0, "time": start}

    def report(fraction: float, message: str) -> None:
        now = time.perf_counter()
        if fraction - reported["fraction"] >= step or now - reported["time"] >= every_s:
            reported.update(fraction=fraction, time=now)
            print(
                f"design-search: {100 * fraction:.0f} % ({message}), {now - start:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    return report


def run_search(args: argparse.Namespace) -> dict:
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    space = SearchSpace(
        parts=parts,
        relay_lenses=_range(args.relay_lenses, "--relay-lenses"),
        collimator_lenses=_range(args.collimator_lenses, "--collimator-lenses"),
        objectives_mm=tuple(_floats(args.objectives, "--objectives")),
        fnum=args.fnum,
        shortlist=args.shortlist,
        refine=args.refine,
        max_nfev=args.max_nfev,
        prefer_within=args.prefer_within,
    )
    start, cancel = time.perf_counter(), threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C keeps the ranking
    try:
        result = design_search(
            space,
            load_catalog(args.lens_file or ()),
            progress=search_progress(start),
            cancel=cancel,
            scheduler=args.scheduler,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    runtime = time.perf_counter() - start
    name = args.name or Path(args.out).stem
    design = result.design(name, f"found by retina design-search over {', '.join(parts)}")
    design.notes["runtime_s"] = round(runtime, 1)
    if not result.complete:
        design.notes["cancelled"] = True
        print(
            "design-search: cancelled; the best candidate ranked so far is saved (refine it by "
            "running the search again to the end)",
            file=sys.stderr,
        )
    save_design(design, args.out)
    best = result.best
    return {
        "out": args.out,
        "relay": list(best.relay.parts),
        "relay_gaps_mm": list(best.relay.gaps_mm),
        "collimator": list(best.collimator.parts),
        "collimator_gaps_mm": list(best.collimator.gaps_mm),
        "relay_focal_mm": best.relay_focal_mm,
        "collimator_focal_mm": best.collimator_focal_mm,
        "worst_rms_um": best.worst_rms_um,
        "evaluated": result.evaluated,
        "runtime_s": runtime,
    }


def register(subparsers: argparse._SubParsersAction) -> None:
    spot = subparsers.add_parser("spot", help="real-ray spot diagram of a lens stack or facility")
    spot.add_argument("--lens", metavar="PART[,PART...]", help="catalogue parts, ':R' reversed")
    spot.add_argument("--gaps", metavar="MM,...", help="air gaps between the lenses")
    spot.add_argument("--epd", type=float, metavar="MM", help="entrance pupil diameter")
    spot.add_argument("--fields", metavar="DEG,...", help="field angles of the collimated beam")
    spot.add_argument("--wavelengths", default=",".join(map(str, FRAUNHOFER_NM)), metavar="NM,...")
    spot.add_argument(
        "--focus",
        choices=("paraxial", "best"),
        help="image plane: paraxial or best focus (default paraxial for --lens; for --design "
        "best, the screen stage focused as on the bench)",
    )
    spot.add_argument("--design", metavar="FILE.toml", help="facility design file")
    spot.add_argument("--objective", type=float, metavar="MM", help="camera focal length")
    spot.add_argument("--fnum", type=float, metavar="N", help="camera f-number")
    spot.add_argument(
        "--camera",
        choices=CAMERA_PLACEMENTS,
        default="vignetting",
        help="facility camera pupil: least-vignetting distance, or fitted with --focus best",
    )
    spot.add_argument(
        "--criterion",
        choices=FOCUS_CRITERIA,
        default="sum",
        help="--focus best on a facility: summed squared spots, or the worst field's",
    )
    spot.add_argument("--png", metavar="FILE", help="write the facility spot diagram as PNG")
    spot.add_argument("--rings", type=int, default=12, help="hexapolar pupil rings (default 12)")
    spot.add_argument(
        "--lens-file",
        action="append",
        metavar="FILE",
        help="extra vendor .zmx/.zmf or catalogue .json (repeatable)",
    )
    add_json_flag(spot)
    spot.set_defaults(func=run_spot)

    search = subparsers.add_parser("design-search", help="low-aberration relay/collimator search")
    search.add_argument("--parts", required=True, metavar="PART,...", help="catalogue parts")
    search.add_argument("--relay-lenses", default="1-3", metavar="N-M")
    search.add_argument("--collimator-lenses", default="1-2", metavar="N-M")
    search.add_argument("--objectives", default="25,50", metavar="MM,...")
    search.add_argument("--fnum", type=float, default=2.8)
    search.add_argument("--shortlist", type=int, default=8, help="groups of each kind paired")
    search.add_argument("--refine", type=int, default=6, help="pairs whose gaps are fitted")
    search.add_argument("--max-nfev", type=int, default=40, help="least-squares evaluations")
    search.add_argument(
        "--prefer-within",
        type=float,
        default=0.1,
        metavar="FRACTION",
        help="choose the longest focal lengths among designs this close to the best worst spot "
        "(default 0.1; 0: the smallest worst spot)",
    )
    search.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (tcp://host:port)")
    search.add_argument("--name", help="the design's name (default: the --out file's stem)")
    search.add_argument("--lens-file", action="append", metavar="FILE")
    search.add_argument("--out", required=True, metavar="FILE.toml")
    add_json_flag(search)
    search.set_defaults(func=run_search)
