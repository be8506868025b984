"""The design search on a tiny catalogue subset (kept small to stay fast)."""

import threading
import time
from dataclasses import replace

import pytest

import retina_gui.core.design.work as work_module
from hardware.base import OperationCancelledError
from retina_gui.core.design.catalog import load_catalog
from retina_gui.core.design.facility import (
    FacilityDesign,
    LensGroup,
    build_facility,
    camera_range_mm,
    group_surfaces,
    minimum_gaps_mm,
    spot_table,
)
from retina_gui.core.design.search import (
    RIM_CLEARANCE_MM,
    SearchSpace,
    WorkEstimate,
    design_search,
    group_options,
    spot_costs,
    with_clear_gaps,
)
from retina_gui.core.design.tracer import gauss_pupil
from retina_gui.core.errors import RetinaError

# the search's mechanics on the lenses to their full diameters: no pair of AC508-150-A and
# AC508-200-A doublets stays unvignetted over the 4-22 deg FoV range at their clear apertures
FULL = load_catalog().full_apertures()
TINY = SearchSpace(
    parts=("AC508-150-A", "AC508-200-A"),
    relay_lenses=(2, 2),
    collimator_lenses=(2, 2),
    screen_mm=(0.0, 9.6),
    pupil=(2, 8),
    refine_pupil=(2, 12),
    shortlist=2,
    refine=1,
    max_nfev=4,
)


def test_group_options_counts():
    groups = group_options(["A", "B"], 1, 2, True)
    # 4 oriented parts: 4 singles + C(5, 2) = 10 unordered pairs with repeats
    assert len(groups) == 14
    assert all(len(g.gaps_mm) == len(g.parts) - 1 for g in groups)


def test_tiny_search_improves_on_what_it_traced():
    calls = []
    result = design_search(
        TINY, FULL, progress=lambda fraction, text: calls.append((fraction, text))
    )
    fractions = [fraction for fraction, _ in calls]
    assert fractions[-1] == pytest.approx(1.0) and result.complete
    assert calls[-1][1].startswith("refinement 1/1")
    assert any("left" in text for _, text in calls)  # an ETA once every stage has a rate
    assert result.best.feasible and len(result.best.relay.parts) == 2
    refined = [c.worst_rms_um for c in result.ranked if c.screen_shifts_mm]
    assert result.best.worst_rms_um <= min(refined) * (1 + TINY.prefer_within)
    assert result.best.worst_rms_um < 100
    design = result.design()
    assert design.notes["worst_rms_um"] == pytest.approx(result.best.worst_rms_um, abs=1e-3)


def test_search_cancel():
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(OperationCancelledError, match="while screening"):
        design_search(TINY, FULL, cancel=cancel)


def test_a_cancelled_refinement_stops_within_a_trace_and_keeps_the_ranked_pairs():
    space = replace(TINY, refine=2, max_nfev=40)
    cancel, cancelled_at = threading.Event(), []

    def cancel_now() -> None:
        cancelled_at.append(time.monotonic())
        cancel.set()

    def progress(fraction: float, text: str) -> None:
        if text.startswith("pairing 4/4"):  # every pair traced: cancel once refining
            threading.Timer(0.5, cancel_now).start()

    result = design_search(space, FULL, progress=progress, cancel=cancel)
    assert cancelled_at and time.monotonic() - cancelled_at[0] < 1.0
    assert not result.complete and result.evaluated == 20 + 4  # screened, paired, none refined
    assert result.ranked and all(not c.screen_shifts_mm for c in result.ranked)  # pairs only
    assert result.best in result.ranked


def test_the_work_estimate_weighs_the_stages_by_their_measured_time():
    now = [0.0]
    estimate = WorkEstimate({"a": 10, "b": 2}, {"a": 1.0, "b": 50.0}, clock=lambda: now[0])
    assert estimate.fraction() == 0.0 and estimate.remaining_s() is None
    estimate.start("a", 10)
    for _ in range(10):
        now[0] += 0.1
        estimate.finished("a")
    # by prior weight the 10 cheap items are 10 of 110: the bar is not at 10/12 = 83 %
    assert estimate.fraction() == pytest.approx(10 / 110)
    assert estimate.remaining_s() == pytest.approx(2 * 50 * 0.1)  # b costed from a's rate
    estimate.start("b", 2)
    now[0] += 20.0
    estimate.finished("b")  # b is measured slower than its prior: the estimate follows
    assert estimate.remaining_s() == pytest.approx(20.0)
    assert estimate.fraction() == pytest.approx((1.0 + 20.0) / (1.0 + 40.0))
    assert estimate.message("b") == "b 1/2, about 20 s left"


def test_search_rejects_unknown_parts_and_bad_counts():
    with pytest.raises(RetinaError, match="unknown lens"):
        design_search(SearchSpace(parts=("NOPE-1",)))
    with pytest.raises(RetinaError, match="lens counts"):
        SearchSpace(parts=("AC508-150-A",), relay_lenses=(0, 4))


def test_search_on_a_dask_cluster_matches_in_process(monkeypatch):
    distributed = pytest.importorskip("dask.distributed")
    # polls far shorter than a work item: most of them find nothing finished, and must go on
    monkeypatch.setattr(work_module, "POLL_S", 0.001)
    space = SearchSpace(
        parts=("AC508-150-A",),
        relay_lenses=(2, 2),
        collimator_lenses=(2, 2),
        screen_mm=(0.0, 9.6),
        pupil=(2, 8),
        shortlist=2,
        refine=0,
    )
    local = design_search(space, FULL)
    cluster = distributed.LocalCluster(processes=False, n_workers=1, dashboard_address=None)
    with cluster, distributed.Client(cluster.scheduler_address) as client:
        remote = design_search(space, FULL, scheduler=client)
    assert remote.best.worst_rms_um == pytest.approx(local.best.worst_rms_um, rel=1e-9)


def test_spot_costs_penalise_impossible_placements():
    catalog = load_catalog()
    relay, collimator = group_options(["AC254-050-A"], 1, 1, False)[0], None
    collimator = group_options(["AC254-050-A"], 1, 1, False)[0]
    costs = spot_costs(relay, collimator, catalog, TINY)
    assert costs.shape == (2, 2)  # objectives x fields, polychromatic
    assert costs.max() > 100


def test_refinement_fits_the_camera_inside_the_vignetting_limit():
    result = design_search(TINY, FULL)
    refined = [c for c in result.ranked if c.camera_shifts_mm and any(c.camera_shifts_mm)]
    assert refined, "the refinement moved no camera"
    best = refined[0]
    catalog = FULL
    low_high = [camera_range_mm(best_design(best), f, TINY.fnum, FULL) for f in TINY.objectives_mm]
    for shift, (low, high) in zip(best.camera_shifts_mm, low_high, strict=True):
        assert low - 1e-9 <= shift <= high + 1e-9
    moved = spot_costs(
        best.relay,
        best.collimator,
        catalog,
        TINY,
        best.camera_shifts_mm,
        best.screen_shifts_mm,
        TINY.refine_pupil,
    )
    assert best.worst_rms_um == pytest.approx(moved.max(), rel=1e-9)
    assert result.design().notes["camera_shifts_mm"] == [
        round(v, 3) for v in result.best.camera_shifts_mm
    ]


def test_a_refined_cost_is_the_facility_spot_table():
    result = design_search(TINY, FULL)
    best = result.best
    assert len(best.screen_shifts_mm) == len(TINY.objectives_mm)
    for number, objective in enumerate(TINY.objectives_mm):
        model = build_facility(
            best_design(best),
            objective,
            TINY.fnum,
            FULL,
            best.screen_shifts_mm[number],
            best.camera_shifts_mm[number],
        )
        rows = spot_table(model, TINY.screen_mm, gauss_pupil(*TINY.refine_pupil))
        table = [row["rms_um"] for row in rows]
        costs = best.rms_um[number * len(TINY.screen_mm) : (number + 1) * len(TINY.screen_mm)]
        assert costs == pytest.approx(table, rel=1e-9)


def test_search_keeps_lens_rims_apart():
    catalog = load_catalog()
    concave_after_convex = LensGroup(("AC508-100-A", "LC1093-A"), (0.0,))
    least = minimum_gaps_mm(concave_after_convex, catalog, 0.0)[0]
    assert least > 3  # the concave face's sag, minus the doublet's rear sag, at the rim
    assert with_clear_gaps(concave_after_convex, 2.0, catalog).gaps_mm[0] == pytest.approx(
        least + RIM_CLEARANCE_MM
    )
    with pytest.raises(RetinaError, match="would touch inside their diameter"):
        group_surfaces(LensGroup(("AC508-100-A", "LC1093-A"), (least / 2,)), catalog)
    convex_pair = LensGroup(("AC508-100-A:R", "AC508-100-A"), (0.0,))
    assert minimum_gaps_mm(convex_pair, catalog, 0.0) == (0.0,)


def best_design(candidate) -> FacilityDesign:
    return FacilityDesign("candidate", candidate.relay, candidate.collimator)


def test_without_a_preference_margin_the_smallest_worst_spot_wins():
    result = design_search(replace(TINY, prefer_within=0.0, refine=2), FULL)
    refined = [c.worst_rms_um for c in result.ranked if c.screen_shifts_mm]
    assert len(refined) == 2
    assert result.best.worst_rms_um == min(refined)
