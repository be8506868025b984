"""`retina spot` and `retina design-search`: real-ray spot diagrams, low-aberration search."""

from __future__ import annotations

import argparse
import importlib.util
import math
import signal
import socket
import sys
import threading
import time

from retina_gui.cli import add_json_flag
from retina_gui.cli.arguments import (
    angle,
    count_range,
    f_number,
    integer,
    name,
    numbers,
    pathname,
    readable_file,
    real,
    scheduler_address,
    scheduler_host_port,
    writable_file,
)
from retina_gui.core.design.analysis import (
    FRAUNHOFER_NM,
    RMS_DEFINITION,
    ObjectSpec,
    back_focal_mm,
    distortion_pct,
    effective_focal_mm,
    field_curvature,
    paraxial_image_z,
    rms_definition,
    spot_diagram,
    wavelength_weights,
)
from retina_gui.core.design.catalog import LensCatalog, load_catalog
from retina_gui.core.design.configuration import traced_coverage
from retina_gui.core.design.facility import (
    CAMERA_PLACEMENTS,
    CLEAR_APERTURES,
    FOCUS_CRITERIA,
    FacilityDesign,
    FacilityModel,
    at_aperture,
    build_facility,
    focus_facility,
    load_design,
    save_design,
    spot_png,
    spot_table,
)
from retina_gui.core.design.prescription import Lens
from retina_gui.core.design.search import SearchSpace, design_search
from retina_gui.core.design.tracer import (
    GAUSS_ARMS,
    GAUSS_RINGS,
    OpticalSystem,
    collimated_stack,
    gauss_pupil,
    hexapolar,
    square_grid,
)
from retina_gui.core.errors import RetinaError

CAMERA_DEFAULTS = ("vignetting", "sum")  # --camera and --criterion
MAX_RINGS = 50  # pupil quadrature rings
MAX_ARMS = 200  # and arms: 10 000 rays per field and wavelength
DRAWN_PUPILS = {"hexapolar": lambda: hexapolar(12), "square": lambda: square_grid(25)}
MAX_VALUES = 50  # in a comma-separated list of fields, gaps or objectives
MAX_WAVELENGTHS = 20
MAX_RAYS = 2_000_000  # traced at once: about 1 GB of ray state
MAX_SHORTLIST = 100  # the search traces shortlist x shortlist pairs
MAX_REFINE = 100
MAX_NFEV = 1000
SCHEDULER_TIMEOUT_S = 5.0


def _lenses(catalog: LensCatalog, text: str) -> list[Lens]:
    lenses = [catalog.get(part) for part in text.split(",") if part.strip()]
    if not lenses:
        raise RetinaError(f"--lens takes catalogue parts PART[,PART...], got {text!r}")
    return lenses


def _check_stack(args: argparse.Namespace, catalog: LensCatalog) -> dict:
    """A lens-stack spot: its lenses, their gaps, and a beam that the first lens lets through."""
    if args.epd is None or args.fields is None:
        raise RetinaError("a lens-stack spot needs --epd MM and --fields DEG,...")
    facility = (args.objective, args.fnum, args.png, args.camera, args.criterion)
    if facility != (None, None, None, *CAMERA_DEFAULTS):
        raise RetinaError(
            "--objective, --fnum, --png, --camera and --criterion are for a facility spot "
            "(--design), not for --lens"
        )
    lenses = _lenses(catalog, args.lens)
    gaps = args.gaps or ()
    if len(gaps) != len(lenses) - 1:
        raise RetinaError(
            f"--gaps gives {len(gaps)} air gaps for {len(lenses)} lenses: give {len(lenses) - 1}"
        )
    aperture = 2 * lenses[0].clear_semi_diameters_mm()[0]
    if args.epd > aperture:
        raise RetinaError(
            f"--epd {args.epd:g} mm is wider than {lenses[0].part}'s clear aperture "
            f"({aperture:g} mm): give at most {aperture:g}"
        )
    rays = args.rings * args.arms * len(args.fields) * len(args.wavelengths)
    if rays > MAX_RAYS:
        raise RetinaError(
            f"{rays} rays ({len(args.fields)} fields x {len(args.wavelengths)} wavelengths x "
            f"--rings {args.rings} x --arms {args.arms}) do not fit in memory: at most {MAX_RAYS}"
        )
    return {"lenses": lenses, "system": collimated_stack(lenses, gaps, args.epd)}


def _check_facility(args: argparse.Namespace, catalog: LensCatalog) -> dict:
    """A facility spot: the design, placed for the camera (a quick paraxial placement)."""
    if args.objective is None or args.fnum is None:
        raise RetinaError("a facility spot needs --objective MM and --fnum N with --design")
    if args.epd is not None or args.fields is not None or args.gaps is not None:
        raise RetinaError("--epd, --fields and --gaps are for a lens-stack spot, not --design")
    if (args.focus or "best") != "best" and (args.camera, args.criterion) != CAMERA_DEFAULTS:
        raise RetinaError("--camera best and --criterion worst fit the placement: add --focus best")
    design, catalog = at_aperture(
        load_design(readable_file(args.design, "--design")), catalog, args.clear_aperture
    )
    placed = build_facility(design, args.objective, args.fnum, catalog)
    if args.png:
        writable_file(args.png, "--png", (".png",))
    return {"catalog": catalog, "design": design, "placed": placed}


def check_spot(args: argparse.Namespace) -> dict:
    """The lenses or the design, the beam and the outputs, before any ray is traced."""
    if (args.lens is None) == (args.design is None):
        raise RetinaError("give either --lens PART[,PART...] or --design FILE.toml")
    if args.wavelength_weights is not None:
        wavelength_weights(args.wavelength_weights, args.wavelengths)
    catalog = _catalog(args)
    if args.lens is not None:
        return {"catalog": catalog, **_check_stack(args, catalog)}
    return _check_facility(args, catalog)


def _catalog(args: argparse.Namespace) -> LensCatalog:
    """The bundled lenses and --lens-file's, at --clear-aperture."""
    catalog = load_catalog([readable_file(f, "--lens-file") for f in args.lens_file or ()])
    return catalog.full_apertures() if args.clear_aperture == "full" else catalog


def _stack_spot(args: argparse.Namespace, lenses: list[Lens], system: OpticalSystem) -> dict:
    wavelengths = list(args.wavelengths)
    obj = ObjectSpec(args.fields)
    paraxial_z = paraxial_image_z(system)
    focus = args.focus or "paraxial"
    pupil = gauss_pupil(args.rings, args.arms)
    spots = spot_diagram(
        system, obj, paraxial_z, wavelengths, pupil, focus, args.wavelength_weights
    )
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
        "clear_aperture": args.clear_aperture,
        "rms_definition": spots.rms_definition(),
    }


def _facility_spot(
    args: argparse.Namespace, catalog: LensCatalog, design: FacilityDesign, placed: FacilityModel
) -> dict:
    focus = args.focus or "best"
    pupil, weights = gauss_pupil(args.rings, args.arms), args.wavelength_weights
    if focus == "best":
        model = focus_facility(
            design,
            args.objective,
            args.fnum,
            catalog,
            pupil=pupil,
            camera=args.camera,
            criterion=args.criterion,
            weights=weights,
        )
    else:
        model = placed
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
        "rows": spot_table(model, pupil=pupil, weights=weights),
        **traced_coverage(model),
        "clear_aperture": args.clear_aperture,
        "rms_definition": rms_definition(
            pupil.label, FRAUNHOFER_NM, wavelength_weights(weights, FRAUNHOFER_NM)
        ),
    }
    if args.png:
        spot_png(model, args.png, drawn=DRAWN_PUPILS[args.pattern](), weights=weights)
        result["png"] = str(args.png)
    return result


def run_spot(args: argparse.Namespace, catalog: LensCatalog, **inputs) -> dict:
    if args.lens is not None:
        return _stack_spot(args, **inputs)
    return _facility_spot(args, catalog, **inputs)


def search_progress(
    start: float, step: float = 0.05, every_s: float = 30.0, command: str = "design-search"
):
    """A progress callback writing a `command` line to stderr every `step` of the estimated
    work, and at least every `every_s` seconds while it runs (a refinement takes minutes)."""
    reported = {"fraction": -1.0, "time": start}

    def report(fraction: float, message: str) -> None:
        now = time.perf_counter()
        if fraction - reported["fraction"] >= step or now - reported["time"] >= every_s:
            reported.update(fraction=fraction, time=now)
            print(
                f"{command}: {100 * fraction:.0f} % ({message}), {now - start:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    return report


def reachable_scheduler(address: str) -> str:
    """A Dask scheduler that answers, with dask.distributed installed to talk to it."""
    if importlib.util.find_spec("distributed") is None:
        raise RetinaError(
            '--scheduler needs dask.distributed: pip install ".[cluster]" (or search in-process)'
        )
    host, port = scheduler_host_port(address)
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT_S).close()
    except OSError as error:
        raise RetinaError(
            f"--scheduler {address}: no Dask scheduler answers there ({error.strerror or error}); "
            "start one (dask scheduler) or fix the address"
        ) from None
    return address


def check_search(args: argparse.Namespace) -> dict:
    """The catalogue, the parts, the cluster and the output, before any group is screened."""
    catalog = _catalog(args)
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    for part in parts:
        catalog.get(part)
    space = SearchSpace(
        parts=parts,
        relay_lenses=args.relay_lenses,
        collimator_lenses=args.collimator_lenses,
        objectives_mm=args.objectives,
        fnum=args.fnum,
        shortlist=args.shortlist,
        refine=args.refine,
        max_nfev=args.max_nfev,
        prefer_within=args.prefer_within,
        fov_deg=(args.fov_min, args.fov_max),
    )
    writable_file(args.out, "--out", (".toml",))
    try:
        design_name = args.name or name(args.out.stem)
    except argparse.ArgumentTypeError:
        raise RetinaError(
            f"--out: the file name {args.out.name!r} cannot name the design (printable, one "
            "line): give --name"
        ) from None
    if args.scheduler is not None:
        reachable_scheduler(args.scheduler)
    return {"space": space, "catalog": catalog, "design_name": design_name}


def run_search(
    args: argparse.Namespace, space: SearchSpace, catalog: LensCatalog, design_name: str
) -> dict:
    start, cancel = time.perf_counter(), threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: cancel.set())  # Ctrl-C keeps the ranking
    try:
        result = design_search(
            space,
            catalog,
            progress=search_progress(start),
            cancel=cancel,
            scheduler=args.scheduler,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    runtime = time.perf_counter() - start
    design = result.design(
        design_name, f"found by retina design-search over {', '.join(space.parts)}"
    )
    design.notes["runtime_s"] = round(runtime, 1)
    design.notes["clear_aperture"] = args.clear_aperture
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
        "out": str(args.out),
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


def _add_clear_aperture(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--clear-aperture",
        choices=CLEAR_APERTURES,
        default=CLEAR_APERTURES[0],
        help="clear: rays pass inside each lens's clear aperture (the vendor's, else 90 %% of its "
        "diameter) and the design's mounts; full: to the lenses' mechanical edges, no mounts",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    spot = subparsers.add_parser(
        "spot",
        help="real-ray spot diagram of a lens stack or facility",
        description=f"Real-ray spot diagram of a lens stack or facility. {RMS_DEFINITION}.",
    )
    spot.add_argument("--lens", metavar="PART[,PART...]", help="catalogue parts, ':R' reversed")
    spot.add_argument(
        "--gaps",
        type=numbers("--gaps", real("each air gap", open_low=False), MAX_VALUES),
        metavar="MM,...",
        help="air gaps between the lenses",
    )
    spot.add_argument(
        "--epd",
        type=real("the entrance pupil diameter"),
        metavar="MM",
        help="entrance pupil diameter, at most the first lens's clear aperture",
    )
    spot.add_argument(
        "--fields",
        type=numbers(
            "--fields",
            real("each field angle", -90, 90, open_high=True, unit="degrees"),
            MAX_VALUES,
        ),
        metavar="DEG,...",
        help=f"field angles of the collimated beam (at most {MAX_VALUES})",
    )
    spot.add_argument(
        "--wavelengths",
        type=numbers("--wavelengths", real("each wavelength", unit="nm"), MAX_WAVELENGTHS),
        default=FRAUNHOFER_NM,
        metavar="NM,...",
        help=f"at most {MAX_WAVELENGTHS} (default {','.join(map(str, FRAUNHOFER_NM))})",
    )
    spot.add_argument(
        "--focus",
        choices=("paraxial", "best"),
        help="image plane: paraxial or best focus (default paraxial for --lens; for --design "
        "best, the screen stage focused as on the bench)",
    )
    spot.add_argument("--design", type=pathname, metavar="FILE.toml", help="facility design file")
    spot.add_argument(
        "--objective",
        type=real("the objective focal length"),
        metavar="MM",
        help="camera focal length",
    )
    spot.add_argument("--fnum", type=f_number, metavar="N", help="camera f-number")
    spot.add_argument(
        "--camera",
        choices=CAMERA_PLACEMENTS,
        default=CAMERA_DEFAULTS[0],
        help="facility camera pupil: least-vignetting distance, or fitted with --focus best",
    )
    spot.add_argument(
        "--criterion",
        choices=FOCUS_CRITERIA,
        default=CAMERA_DEFAULTS[1],
        help="--focus best on a facility: summed squared spots, or the worst field's",
    )
    spot.add_argument(
        "--png", type=pathname, metavar="FILE.png", help="write the facility spot diagram as PNG"
    )
    spot.add_argument(
        "--wavelength-weights",
        type=numbers(
            "--wavelength-weights",
            real("each wavelength weight", 0.0, math.inf, open_low=False, unit=""),
            MAX_WAVELENGTHS,
        ),
        metavar="W,...",
        help="weight of each wavelength in the polychromatic RMS (default equal)",
    )
    spot.add_argument(
        "--rings",
        type=integer("pupil rings", 1, MAX_RINGS, "more rays do not fit in memory"),
        default=GAUSS_RINGS,
        help=f"pupil quadrature: Gauss-Legendre rings in rho^2, 1 to {MAX_RINGS} "
        f"(default {GAUSS_RINGS})",
    )
    spot.add_argument(
        "--arms",
        type=integer("pupil arms", 1, MAX_ARMS, "more rays do not fit in memory"),
        default=GAUSS_ARMS,
        help=f"pupil quadrature: azimuths, 1 to {MAX_ARMS} (default {GAUSS_ARMS})",
    )
    spot.add_argument(
        "--pattern",
        choices=tuple(DRAWN_PUPILS),
        default="hexapolar",
        help="the rays drawn in --png (12 hexapolar rings or 25 across); the RMS is integrated",
    )
    spot.add_argument(
        "--lens-file",
        action="append",
        type=pathname,
        metavar="FILE",
        help="extra vendor .zmx/.zmf or catalogue .json (repeatable)",
    )
    _add_clear_aperture(spot)
    add_json_flag(spot)
    spot.set_defaults(func=run_spot, check=check_spot)

    search = subparsers.add_parser("design-search", help="low-aberration relay/collimator search")
    search.add_argument("--parts", required=True, metavar="PART,...", help="catalogue parts")
    search.add_argument(
        "--relay-lenses", type=count_range("relay lens counts", 1, 3), default=(1, 3), metavar="N-M"
    )
    search.add_argument(
        "--collimator-lenses",
        type=count_range("collimator lens counts", 1, 3),
        default=(1, 2),
        metavar="N-M",
    )
    search.add_argument(
        "--objectives",
        type=numbers("--objectives", real("each objective focal length"), MAX_VALUES),
        default=(25.0, 50.0),
        metavar="MM,...",
        help="camera focal lengths (default 25,50)",
    )
    search.add_argument("--fnum", type=f_number, default=2.8, help="camera f-number")
    for option, default in (("--fov-min", 4.0), ("--fov-max", 22.0)):
        search.add_argument(
            option,
            type=angle("field of view"),
            default=default,
            metavar="DEG",
            help=f"the cameras' FoV range the facility must serve (default {default:g} deg)",
        )
    search.add_argument(
        "--shortlist",
        type=integer("the shortlist", 1, MAX_SHORTLIST, "the search traces its square of pairs"),
        default=8,
        help=f"groups of each kind paired, 1 to {MAX_SHORTLIST}",
    )
    search.add_argument(
        "--refine",
        type=integer("the refined pairs", 0, MAX_REFINE),
        default=6,
        help=f"pairs whose gaps are fitted, 0 to {MAX_REFINE}",
    )
    search.add_argument(
        "--max-nfev",
        type=integer("the least-squares evaluations", 1, MAX_NFEV),
        default=40,
        help=f"least-squares evaluations per refinement, 1 to {MAX_NFEV}",
    )
    search.add_argument(
        "--prefer-within",
        type=real("the preference margin", 0.0, math.inf, open_low=False, unit=""),
        default=0.1,
        metavar="FRACTION",
        help="choose the longest focal lengths among designs this close to the best worst spot "
        "(default 0.1; 0: the smallest worst spot)",
    )
    search.add_argument(
        "--scheduler",
        type=scheduler_address,
        metavar="ADDRESS",
        help="Dask scheduler (tcp://host:port)",
    )
    search.add_argument(
        "--name", type=name, help="the design's name (default: the --out file's stem)"
    )
    search.add_argument("--lens-file", action="append", type=pathname, metavar="FILE")
    _add_clear_aperture(search)
    search.add_argument(
        "--out", type=pathname, required=True, metavar="FILE.toml", help="the design file written"
    )
    add_json_flag(search)
    search.set_defaults(func=run_search, check=check_search)
