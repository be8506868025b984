"""Automatic low-aberration design search over commercial lenses (paper section 4.3).

Relay groups (1-3 lenses) and collimator groups (1-2 lenses) are drawn from a catalogue subset,
each lens either way round. The search runs in three stages:

1. screening: each relay group is traced with an ideal collimator and each collimator group with
   an ideal relay (the paper's nominal 86.8 and 82.8 mm), for every objective at f/N;
2. pairing: the best-screened groups are paired, pairs whose equivalent focal lengths (f_r, f_c)
   fall outside the feasible region (feasibility map: rail, minimum gaps, vignetting over the
   FoV range) are dropped, and the rest are traced together;
3. refinement: the air gaps of the best pairs (never below the rim clearance), each objective's
   screen focus and, with `fit_camera`, its camera pupil distance are fitted by
   scipy.optimize.least_squares on the RMS spots of every field and objective; the winner is the
   lowest worst-case RMS, preferring longer focal lengths among designs within `prefer_within`.

Spot costs are polychromatic RMS radii, the spot table's pupil integrals. Screening and pairing
refocus the detector in closed form (analysis.best_focus_z), a cheap stand-in for focusing the
screen stage; the refinement focuses the screen with the detector at the camera's focus, as the
spot table does, so a refined candidate's cost is its table. A vignetted share of the pupil
costs that share of FAILED_RMS_UM, so a fitted camera stays inside the vignetting limit. Work
items are independent, so they run in-process (with a progress callback and a cancel flag) or
on a Dask distributed cluster given its scheduler address.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from hardware.base import OperationCancelledError
from retina_gui.core.design.analysis import (
    FRAUNHOFER_NM,
    ObjectSpec,
    SpotDiagram,
    best_focus_z,
    trace_pupil,
    wavelength_weights,
)
from retina_gui.core.design.catalog import LensCatalog, load_catalog
from retina_gui.core.design.facility import (
    TABLE_SCREEN_MM,
    FacilityDesign,
    LensGroup,
    build_facility,
    camera_range_mm,
    group_equivalent,
    group_surfaces,
    minimum_gaps_mm,
)
from retina_gui.core.design.tracer import GAUSS_ARMS, GAUSS_RINGS, gauss_pupil
from retina_gui.core.design.work import map_tasks
from retina_gui.core.errors import RetinaError
from retina_gui.core.preliminary.feasibility import (
    DEFAULT_LIMITS,
    DesignClass,
    FacilityLimits,
    evaluate_design,
    fov_range_deg,
)

FAILED_RMS_UM = 5000.0  # cost of a placement that cannot be traced (overlap, all rays lost)
RMS_SCALE_UM = 20.0  # scale of the gap-refinement residuals
RIM_CLEARANCE_MM = 0.5  # air the search leaves between neighbouring lenses (mounting)
FOCUS_RANGE_MM = 20.0  # screen focus travel the refinement may use, either way
# Prior cost of a work item, in screening items (one core's CPU time, 4 AC508 parts: screening
# 0.019 s, pairing 0.078 s, refinement 23 s at 40 evaluations); replaced by measured rates as
# items finish.
STAGE_WEIGHTS = {"screening": 1.0, "pairing": 4.1}
REFINE_WEIGHT_PER_NFEV = 30.0
Progress = Callable[[float, str], None]  # (fraction of the estimated work, message)


@dataclass(frozen=True)
class SearchSpace:
    """What the search may combine and how hard it looks."""

    parts: tuple[str, ...]
    relay_lenses: tuple[int, int] = (1, 3)
    collimator_lenses: tuple[int, int] = (1, 2)
    both_orientations: bool = True
    initial_gap_mm: float = 2.0
    gap_bounds_mm: tuple[float, float] = (0.5, 80.0)
    objectives_mm: tuple[float, ...] = (25.0, 50.0)
    fnum: float = 2.8
    screen_mm: tuple[float, ...] = TABLE_SCREEN_MM
    pupil: tuple[int, int] = (3, 12)  # quadrature rings x arms while screening and pairing
    refine_pupil: tuple[int, int] = (GAUSS_RINGS, GAUSS_ARMS)  # refining: the spot table's
    nominal_relay_mm: float = 82.8
    nominal_collimator_mm: float = 86.8
    shortlist: int = 8
    refine: int = 6
    max_nfev: int = 40
    fit_camera: bool = True
    prefer_within: float = 0.1
    limits: FacilityLimits = DEFAULT_LIMITS
    fov_deg: tuple[float, float] = (4.0, 22.0)  # the cameras' FoV range the facility must serve

    def __post_init__(self) -> None:
        if not self.parts:
            raise RetinaError("the design search needs at least one catalogue part")
        fov_range_deg(*self.fov_deg)  # a RetinaError naming a FoV range it cannot take
        for low, high in (self.relay_lenses, self.collimator_lenses):
            if not 1 <= low <= high <= 3:
                raise RetinaError("lens counts per group must satisfy 1 <= min <= max <= 3")


@dataclass(frozen=True)
class Candidate:
    """A relay/collimator pair with its spot cost (um) over objectives, fields, wavelengths."""

    relay: LensGroup
    collimator: LensGroup
    rms_um: tuple[float, ...] = ()
    relay_focal_mm: float = math.nan
    collimator_focal_mm: float = math.nan
    feasible: bool = True
    camera_shifts_mm: tuple[float, ...] = ()  # per objective, from the least-vignetting distance
    screen_shifts_mm: tuple[float, ...] = ()  # per objective, the screen focus (refined only)

    @property
    def worst_rms_um(self) -> float:
        return max(self.rms_um) if self.rms_um else math.inf


@dataclass
class SearchResult:
    """The chosen design; `ranked` lists the refined candidates (best first, costs from the spot
    table) and then the traced pairs (best first, closed-form refocus)."""

    best: Candidate
    ranked: list[Candidate]
    evaluated: int
    notes: dict = field(default_factory=dict)
    complete: bool = True  # False: cancelled, ranked from the work items finished by then

    def design(self, name: str = "retina-final", description: str = "") -> FacilityDesign:
        best = self.best
        notes = {
            "worst_rms_um": round(best.worst_rms_um, 3),
            "relay_focal_mm": round(best.relay_focal_mm, 3),
            "collimator_focal_mm": round(best.collimator_focal_mm, 3),
            "camera_shifts_mm": [round(v, 3) for v in best.camera_shifts_mm],
            "screen_shifts_mm": [round(v, 3) for v in best.screen_shifts_mm],
            **self.notes,
        }
        return FacilityDesign(name, best.relay, best.collimator, description, notes=notes)


def group_options(parts: Sequence[str], low: int, high: int, both: bool) -> list[LensGroup]:
    """Every group of `low`-`high` lenses from `parts` (with repeats, order-free), each lens as
    sold or reversed, with zero gaps (the search sets the gaps)."""
    oriented = [p for part in parts for p in ((part, f"{part}:R") if both else (part,))]
    groups = []
    for count in range(low, high + 1):
        for combo in itertools.combinations_with_replacement(oriented, count):
            groups.append(LensGroup(combo, (0.0,) * (count - 1)))
    return groups


def with_gaps(group: LensGroup, gap_mm: float | Sequence[float]) -> LensGroup:
    gaps = [gap_mm] * (len(group.parts) - 1) if np.isscalar(gap_mm) else list(gap_mm)
    return replace(group, gaps_mm=tuple(float(g) for g in gaps))


def with_clear_gaps(group: LensGroup, gap_mm: float, catalog: LensCatalog) -> LensGroup:
    """`group` with every air gap `gap_mm`, or wider where the rims need RIM_CLEARANCE_MM."""
    least = minimum_gaps_mm(with_gaps(group, 0.0), catalog, RIM_CLEARANCE_MM)
    return with_gaps(group, [max(gap_mm, g) for g in least])


def spot_costs(
    relay: LensGroup,
    collimator: LensGroup,
    catalog: LensCatalog,
    space: SearchSpace,
    camera_shifts_mm: Sequence[float] | None = None,
    screen_shifts_mm: Sequence[float] | None = None,
    pupil: tuple[int, int] | None = None,
) -> np.ndarray:
    """Polychromatic RMS spot radii (um, the pupil integrals of analysis.SpotDiagram),
    (objectives x fields), with each objective's camera moved `camera_shifts_mm` from its
    least-vignetting distance: on the detector at the camera's focus with the screen focused by
    `screen_shifts_mm` (the spot table), or without them on the detector refocused in closed
    form. `pupil` (rings, arms; default `space.pupil`) is the pupil quadrature."""
    design = FacilityDesign("candidate", relay, collimator)
    sampling = gauss_pupil(*(space.pupil if pupil is None else pupil))
    wavelengths = FRAUNHOFER_NM
    spectrum = wavelength_weights(None, wavelengths)
    count = len(space.objectives_mm)
    cameras = camera_shifts_mm if camera_shifts_mm is not None else [0.0] * count
    screens = screen_shifts_mm if screen_shifts_mm is not None else [None] * count
    costs = []
    for objective, camera, screen in zip(space.objectives_mm, cameras, screens, strict=True):
        try:
            model = build_facility(design, objective, space.fnum, catalog, screen or 0.0, camera)
            obj = ObjectSpec(space.screen_mm, 0.0)
            rays, shape, area = trace_pupil(model.system, obj, sampling, wavelengths)
            z = best_focus_z(rays, shape, area) if screen is None else model.detector_z_mm
            xy = rays.at_z(z).reshape(*shape, 2)
            valid = rays.valid.reshape(shape)
            spots = SpotDiagram(
                obj.fields, wavelengths, xy, valid, z, area, spectrum, sampling.label
            )
            rms, lost = spots.polychromatic_rms_um(), spots.vignetted_fraction()
            failed = (lost > 0.5) | ~np.isfinite(rms)  # a field that loses half its pupil fails
            costs.append(np.where(failed, FAILED_RMS_UM, rms + FAILED_RMS_UM * lost))
        except RetinaError:
            costs.append(np.full(len(space.screen_mm), FAILED_RMS_UM))
    return np.array(costs)


def _evaluate(task: tuple, cancel: threading.Event | None = None) -> Candidate:
    """One work item: trace a pair as it is ('pair') or fit its placement ('refine'); a set
    `cancel` stops a refinement between two spot traces (OperationCancelledError)."""
    kind, relay, collimator, catalog, space = task
    cameras, screens, pupil = (0.0,) * len(space.objectives_mm), None, space.pupil
    if kind == "refine":
        relay, collimator, screens, cameras = refine_placement(
            relay, collimator, catalog, space, cancel
        )
        pupil = space.refine_pupil
    costs = spot_costs(relay, collimator, catalog, space, cameras, screens, pupil).ravel()
    f_r = float(group_equivalent(relay, catalog).focal_mm)
    f_c = float(group_equivalent(collimator, catalog).focal_mm)
    return Candidate(
        relay,
        collimator,
        tuple(float(c) for c in costs),
        f_r,
        f_c,
        is_feasible(relay, collimator, catalog, space.limits, space.fov_deg),
        tuple(float(v) for v in cameras),
        tuple(float(v) for v in screens or ()),
    )


def is_feasible(
    relay: LensGroup,
    collimator: LensGroup,
    catalog: LensCatalog,
    limits: FacilityLimits,
    fov_deg: tuple[float, float] = (4.0, 22.0),
) -> bool:
    """(f_r, f_c) inside the feasible region over the FoV range (paper section 4.2: 4-22 deg),
    with the groups' own clear radii in the vignetting constraint."""
    f_r = float(group_equivalent(relay, catalog).focal_mm)
    f_c = float(group_equivalent(collimator, catalog).focal_mm)
    if not (f_r > 0 and f_c > 0):
        return False
    radius_r = min(s.semi_diameter_mm for s in group_surfaces(relay, catalog))
    radius_c = min(s.semi_diameter_mm for s in group_surfaces(collimator, catalog))
    limits = replace(limits, relay_radius_mm=radius_r, collimator_radius_mm=radius_c)
    found = evaluate_design(f_r, f_c, fov_range_deg(*fov_deg), limits)
    return not bool(np.any(found.violations.classes() != DesignClass.FEASIBLE))


def refine_placement(
    relay: LensGroup,
    collimator: LensGroup,
    catalog: LensCatalog,
    space: SearchSpace,
    cancel: threading.Event | None = None,
) -> tuple[LensGroup, LensGroup, tuple[float, ...], tuple[float, ...]]:
    """Air gaps (inside `space.gap_bounds_mm`, never below the rim clearance), each objective's
    screen focus and, with `space.fit_camera`, camera shift (inside the starting placement's
    camera_range_mm) minimising the spot table's RMS radii: a summed focus per objective first,
    then least squares on the RMS radii from two starts (gaps as given, mid-range), then a
    polish of the better fit on the squared radii (the sum of RMS^4 leans on the worst spots,
    towards the minimax the search ranks by). Returns the groups, screen and camera shifts; a
    set `cancel` raises OperationCancelledError at the next spot trace."""
    n_r, n_c, n_obj = len(relay.gaps_mm), len(collimator.gaps_mm), len(space.objectives_mm)
    n_gap, n_cam = n_r + n_c, n_obj if space.fit_camera else 0
    least = [
        max(space.gap_bounds_mm[0], g)
        for group in (relay, collimator)
        for g in minimum_gaps_mm(group, catalog, RIM_CLEARANCE_MM)
    ]
    low = [*least, *[-FOCUS_RANGE_MM] * n_obj]
    high = [*[max(space.gap_bounds_mm[1], g + 1.0) for g in least], *[FOCUS_RANGE_MM] * n_obj]
    if n_cam:
        design = FacilityDesign("candidate", relay, collimator)
        try:
            ranges = [camera_range_mm(design, f, space.fnum, catalog) for f in space.objectives_mm]
        except RetinaError:
            ranges = [(0.0, 0.0)] * n_cam
        # a vignetting start leaves no range: its camera may still move a millimetre either way
        low += [min(r[0], -1.0) for r in ranges]
        high += [max(r[1], 1.0) for r in ranges]
    low, high = np.array(low), np.array(high)

    def split(x: np.ndarray) -> tuple[LensGroup, LensGroup, np.ndarray, np.ndarray | None]:
        cameras = x[n_gap + n_obj :] if n_cam else None
        return (
            with_gaps(relay, x[:n_r]),
            with_gaps(collimator, x[n_r:n_gap]),
            x[n_gap:][:n_obj],
            cameras,
        )

    def check() -> None:
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError("design search cancelled")

    def costs(x: np.ndarray) -> np.ndarray:
        check()
        r, c, screens, cameras = split(x)
        found = spot_costs(r, c, catalog, space, cameras, screens, space.refine_pupil).ravel()
        if not is_feasible(r, c, catalog, space.limits, space.fov_deg):
            found = found + FAILED_RMS_UM / 10
        return found / RMS_SCALE_UM

    def focused(gaps: np.ndarray) -> np.ndarray:
        """`gaps` with each objective's screen focus minimising its summed squared spots."""
        x = np.concatenate([gaps, np.zeros(n_obj + n_cam)])
        r, c, _, _ = split(x)
        for k, objective in enumerate(space.objectives_mm):
            alone = replace(space, objectives_mm=(objective,))  # trace this objective only

            def summed(shift: float, alone: SearchSpace = alone) -> float:
                check()
                found = spot_costs(r, c, catalog, alone, [0.0], [shift], space.refine_pupil)
                return float(np.sum(found**2))

            x[n_gap + k] = minimize_scalar(
                summed,
                bounds=(-FOCUS_RANGE_MM, FOCUS_RANGE_MM),
                method="bounded",
                options={"xatol": 1e-2},
            ).x
        return np.clip(x, low, high)

    def fit(residuals, x0: np.ndarray) -> np.ndarray:
        return least_squares(
            residuals,
            x0,
            bounds=(low, high),
            diff_step=1e-3,
            max_nfev=space.max_nfev,
            x_scale=np.r_[[5.0] * n_gap, [0.5] * n_obj, [5.0] * n_cam],
        ).x

    given = np.clip(np.r_[relay.gaps_mm, collimator.gaps_mm], low[:n_gap], high[:n_gap])
    mid = np.clip(np.full(n_gap, sum(space.gap_bounds_mm) / 2), low[:n_gap], high[:n_gap])
    fits = [fit(costs, focused(gaps)) for gaps in ((given, mid) if n_gap else (given,))]
    best = min(fits, key=lambda x: float(np.max(costs(x))))
    polished = fit(lambda x: costs(x) ** 2, best)
    if np.max(costs(polished)) < np.max(costs(best)):
        best = polished
    r, c, screens, cameras = split(best)
    cameras = cameras if cameras is not None else np.zeros(n_obj)
    return r, c, tuple(float(v) for v in screens), tuple(float(v) for v in cameras)


class WorkEstimate:
    """How far a search is and how long it has left: each stage's work items, costed by the
    time its finished items took (wall clock, so a cluster's parallelism counts), or before any
    has finished by its prior weight scaled to the stages measured so far."""

    def __init__(self, counts: dict[str, int], weights: dict[str, float], clock=time.monotonic):
        self.counts, self.weights, self.clock = dict(counts), weights, clock
        self.done = dict.fromkeys(counts, 0)
        self.elapsed = dict.fromkeys(counts, 0.0)
        self._started: dict[str, float] = {}
        self._shown = 0.0  # a progress bar never goes back when a measured rate corrects a prior

    def start(self, stage: str, count: int) -> None:
        self.counts[stage] = count  # the real count, once the stage before it has ranked
        self._started[stage] = self.clock()

    def finished(self, stage: str) -> None:
        self.done[stage] += 1
        self.elapsed[stage] = self.clock() - self._started[stage]

    def seconds_per_item(self, stage: str) -> float | None:
        if self.done[stage]:
            return self.elapsed[stage] / self.done[stage]
        measured = [s for s in self.counts if self.done[s]]
        if not measured:
            return None
        weighted = sum(self.done[s] * self.weights[s] for s in measured)
        return sum(self.elapsed[s] for s in measured) / weighted * self.weights[stage]

    def _costs(self) -> dict[str, float]:
        seconds = {s: self.seconds_per_item(s) for s in self.counts}
        if any(v is None for v in seconds.values()):
            return dict(self.weights)
        return seconds

    def fraction(self) -> float:
        costs = self._costs()
        total = sum(self.counts[s] * costs[s] for s in self.counts)
        done = sum(self.done[s] * costs[s] for s in self.counts) / total if total else 1.0
        self._shown = max(self._shown, done)
        return self._shown

    def remaining_s(self) -> float | None:
        seconds = {s: self.seconds_per_item(s) for s in self.counts}
        if any(v is None for v in seconds.values()):
            return None
        return sum((self.counts[s] - self.done[s]) * seconds[s] for s in self.counts)

    def message(self, stage: str) -> str:
        left = self.remaining_s()
        eta = "" if left is None else f", about {_duration(left)} left"
        return f"{stage} {self.done[stage]}/{self.counts[stage]}{eta}"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _run(
    stage: str,
    tasks: list[tuple],
    estimate: WorkEstimate,
    progress: Progress | None,
    cancel: threading.Event | None,
    scheduler,
) -> tuple[list[Candidate], bool]:
    """The candidates of the finished tasks (in task order) and whether `cancel` stopped it."""
    estimate.start(stage, len(tasks))

    def report() -> None:
        estimate.finished(stage)
        if progress is not None:
            progress(estimate.fraction(), estimate.message(stage))

    results, stopped = map_tasks(
        _evaluate,
        tasks,
        lambda _number, _result: report(),
        cancel,
        scheduler,
        in_process=lambda task: _evaluate(task, cancel),
    )
    return [result for result in results if result is not None], stopped


def design_search(
    space: SearchSpace,
    catalog: LensCatalog | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    scheduler=None,
) -> SearchResult:
    """Search relay/collimator combinations of `space.parts`; `progress(fraction, message)`
    reports the estimated fraction of the work (by each stage's measured time per item) with an
    ETA, and `scheduler` (a Dask scheduler address or Client) runs the work items on a cluster
    instead of in-process. `cancel.set()` stops the search within a spot trace (a poll on a
    cluster): once pairs were traced it returns what was ranked so far (`complete` False),
    before that it raises OperationCancelledError."""
    catalog = catalog or load_catalog()
    for part in space.parts:
        catalog.get(part)  # unknown parts fail before any work
    gap = space.initial_gap_mm
    relays = [
        with_clear_gaps(g, gap, catalog)
        for g in group_options(space.parts, *space.relay_lenses, space.both_orientations)
    ]
    collimators = [
        with_clear_gaps(g, gap, catalog)
        for g in group_options(space.parts, *space.collimator_lenses, space.both_orientations)
    ]
    ideal_relay = LensGroup((f"IDEAL:{space.nominal_relay_mm}",))
    ideal_collimator = LensGroup((f"IDEAL:{space.nominal_collimator_mm}",))
    screen_tasks = [("pair", r, ideal_collimator, catalog, space) for r in relays]
    screen_tasks += [("pair", ideal_relay, c, catalog, space) for c in collimators]
    pairs = min(len(relays), space.shortlist) * min(len(collimators), space.shortlist)
    weights = {**STAGE_WEIGHTS, "refinement": REFINE_WEIGHT_PER_NFEV * space.max_nfev}
    counts = {"screening": len(screen_tasks), "pairing": pairs, "refinement": space.refine}
    estimate = WorkEstimate(counts, weights)
    screened, stopped = _run("screening", screen_tasks, estimate, progress, cancel, scheduler)
    if stopped:
        raise OperationCancelledError("design search cancelled while screening: nothing ranked")
    relay_rank = sorted(screened[: len(relays)], key=lambda c: c.worst_rms_um)
    collimator_rank = sorted(screened[len(relays) :], key=lambda c: c.worst_rms_um)
    pair_tasks = [
        ("pair", r.relay, c.collimator, catalog, space)
        for r in relay_rank[: space.shortlist]
        for c in collimator_rank[: space.shortlist]
    ]
    paired, stopped = _run("pairing", pair_tasks, estimate, progress, cancel, scheduler)
    paired = sorted((c for c in paired if c.feasible), key=lambda c: c.worst_rms_um)
    if not paired:
        if stopped:
            raise OperationCancelledError("design search cancelled before a feasible pair")
        low, high = space.fov_deg
        raise RetinaError(
            "no relay/collimator pair from these parts has equivalent focal lengths inside the "
            f"feasible region over {low:g}-{high:g} deg FoV: add longer-focal or 2-inch lenses "
            "to the search, or narrow the FoV range (--fov-min/--fov-max)"
        )
    refine_tasks = [
        ("refine", c.relay, c.collimator, catalog, space)
        for c in paired[: 0 if stopped else space.refine]
    ]
    refined, stopped_refining = _run(
        "refinement", refine_tasks, estimate, progress, cancel, scheduler
    )
    stopped = stopped or stopped_refining
    refined = sorted((c for c in refined if c.feasible), key=lambda c: c.worst_rms_um)
    ranked = refined + paired  # refined costs are spot tables, paired ones closed-form refocus
    pool = refined or paired
    limit = pool[0].worst_rms_um * (1 + space.prefer_within)
    best = max(
        (c for c in pool if c.worst_rms_um <= limit),
        key=lambda c: c.relay_focal_mm + c.collimator_focal_mm,
    )
    notes = {
        "objectives_mm": list(space.objectives_mm),
        "fnum": space.fnum,
        "fov_deg": list(space.fov_deg),
        "parts_searched": list(space.parts),
        "pairs_traced": len(pair_tasks),
        "groups_screened": len(screen_tasks),
    }
    evaluated = sum(estimate.done.values())
    return SearchResult(best, ranked, evaluated, notes, complete=not stopped)
