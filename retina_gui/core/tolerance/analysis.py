"""Monte Carlo tolerance analysis: each trial is the traced twin of the design with mounting errors
drawn within the tolerances, focused, centred and calibrated as the bench would be, and graded.

A trial opens the twin (hardware.sim with [sim.errors] = the tolerances), focuses the screen stage
on the dot grid's spots as the alignment does (core.focusing: the median spot's sigma measured on
the camera at nine stage positions), centres the screen's image with the workbench's centring
(core.centring: measured on the camera, the screen mount moved), reads the spot table and the
sensor's coverage, calibrates it headless with the workbench's own pipeline (TRIAL_PATTERNS: a
sparser dot grid than the default, for speed) and validates sub-pixel compensation on never-seen
points. The summary gives percentiles over the trials beside those of the nominally mounted twin
(every tolerance 0; the error sources no mounting causes, the panel's emission, the mid-frequency
ripple, the LoS jitter, drawn as in the trials); the sensitivity regresses each figure on how large
each tolerance's errors were drawn in each trial (which tolerance drives it most).
"""

from __future__ import annotations

import math
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hardware.base import CENTRING_ROLES, Bench, HardwareError
from hardware.config import resource_file, shipped_names
from hardware.coverage import sensor_grid
from hardware.presets import load_camera_preset
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.core.calibration.pipeline import PatternSettings, calibrate_bench
from retina_gui.core.calibration.projection import screen_camera_for_bench
from retina_gui.core.centring import centre_screen
from retina_gui.core.compensation.validation import validate_bench
from retina_gui.core.design.work import map_tasks
from retina_gui.core.errors import RetinaError
from retina_gui.core.focusing import focus_screen
from retina_gui.core.storage.documents import document_header
from retina_gui.core.tolerance.tolerances import Tolerances

TOLERANCE_FORMAT_VERSION = 1
TRIAL_PATTERNS = PatternSettings(step_px=36.0)  # ~1,300 dots: a calibration in about 1 s
VALIDATION_POINTS = 300
FIELD_FRACTIONS = (0.0, 1 / 3, 2 / 3, 0.98)  # spot table: along the sensor's diagonal
METRICS = ("worst_spot_rms_um", "coverage", "calibration_p99_arcsec", "compensated_p99_arcsec")
MIN_SENSITIVITY_TRIALS = 10

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class TrialTask:
    profile_text: str  # trial_profile's
    tolerances: Tolerances
    seed: int
    calibrate: bool = True


@dataclass(frozen=True)
class TrialResult:
    """One trial's figures and how large each tolerance's errors were drawn (RMS over that
    tolerance's errors as a fraction of it)."""

    seed: int
    focus_mm: float  # the screen stage's move from its design target that focused it
    centring_mm: tuple[float, float] | None  # the screen mount's move; None: centring failed
    spot_rms_um: tuple[float, ...]  # at FIELD_FRACTIONS of the sensor's half-diagonal
    coverage: float  # share of the sensor that sees the screen
    calibration_p99_arcsec: float | None
    compensated_p99_arcsec: float | None
    drawn: dict[str, float] = field(default_factory=dict)

    @property
    def worst_spot_rms_um(self) -> float:
        return max(self.spot_rms_um)

    def metric(self, name: str) -> float:
        value = getattr(self, name)
        return math.nan if value is None else float(value)


def trial_profile(
    design: str | Path, preset: str, tolerances: Tolerances, settle_ms: float | None = None
) -> str:
    """The text of a simulated bench profile: the twin of `design` with the camera `preset`, its
    hidden mounting errors drawn within `tolerances`, on a simulated clock; `settle_ms` the
    display's settle time when already measured (None: each bench measures it)."""
    text = resource_file("benches", "sim").read_text(encoding="utf-8")
    design_path = str(resource_file("designs", str(design)).resolve())
    settle = "[display]\n" if settle_ms is None else f"[display]\nsettle_ms = {settle_ms!r}\n"
    for old, new in (
        ('camera_preset = "cam-25mm"', f'camera_preset = "{preset}"'),
        ('design = "retina-final"', f"design = {design_path!r}"),
        ('clock = "realtime"', 'clock = "manual"'),
        ("[display]\n", settle),
    ):
        if old not in text:
            raise RetinaError(f"the shipped sim profile no longer reads {old!r}")
        text = text.replace(old, new)
    table = "\n".join(f"{name} = {value!r}" for name, value in tolerances.as_dict().items())
    return f"{text}\n[sim.errors]\n{table}\n"


def preset_for_objective(objective_mm: float) -> str:
    """The shipped camera preset of this focal length."""
    presets = {name: load_camera_preset(name) for name in shipped_names("cameras")}
    for name, preset in presets.items():
        if math.isclose(preset.focal_length_mm, objective_mm, rel_tol=1e-6):
            return name
    known = ", ".join(f"{p.focal_length_mm:g}" for p in presets.values())
    raise RetinaError(f"no shipped camera has a {objective_mm:g} mm objective; use one of {known}")


def _field_points(bench: Bench, fractions: tuple[float, ...]) -> np.ndarray:
    """Screen pixels seen at these fractions of the way from the sensor's centre to a corner."""
    camera = bench.camera
    centre = np.array([(camera.width - 1) / 2, (camera.height - 1) / 2])
    pixels = centre + np.outer(fractions, -centre)
    return truth.camera_to_screen(bench, pixels)


def _focus(bench: Bench) -> float:
    """Focus the screen stage on the dot grid's spots as the alignment does; returns the move
    (mm)."""
    start = bench.stages["screen"].position_mm
    return focus_screen(bench, screen_camera_for_bench(bench)).position_mm - start


def _coverage(bench: Bench) -> float:
    d, camera = bench.display, bench.camera
    xy = truth.camera_to_screen(bench, sensor_grid(camera.width, camera.height, step=16))
    inside = np.all((xy >= -0.5) & (xy <= np.array([d.width, d.height]) - 0.5), axis=1)
    return float(inside.mean())


def _drawn(bench: Bench, tolerances: Tolerances, elements: int) -> dict[str, float]:
    """Each tolerance's drawn errors: their RMS as a fraction of the tolerance."""
    e = truth.hidden_errors(bench)
    lens = np.array(e["element_mountings"])[:elements]
    groups = {
        "decentre_mm": [
            *e["screen_decentre_mm"],
            *e["relay_decentre_mm"],
            *e["collimator_decentre_mm"],
            *e["camera_decentre_mm"],
        ],
        "tilt_deg": [
            *e["screen_tilt_deg"],
            *e["relay_tilt_deg"],
            *e["collimator_tilt_deg"],
            *e["camera_rotation_deg"],
        ],
        "placement_mm": list(e["placement_mm"].values()),
        "screen_rotation_deg": [e["screen_rotation_deg"]],
        "element_decentre_mm": lens[:, :2].ravel(),
        "element_tilt_deg": lens[:, 2:4].ravel(),
        "element_axial_mm": lens[:, 4],
    }
    size = tolerances.as_dict()
    return {
        name: float(np.sqrt(np.mean(np.square(values))) / size[name]) if size[name] > 0 else 0.0
        for name, values in groups.items()
    }


def _trial_bench(profile_text: str, seed: int, use: Callable[[Bench], Any]) -> Any:
    """`use` of the bench of this profile text and seed (closed afterwards)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "tolerance-trial.toml"
        path.write_text(profile_text, encoding="utf-8")
        bench = load_bench(str(path), seed=seed)
        try:
            return use(bench)
        finally:
            bench.close()


def run_trial(task: TrialTask) -> TrialResult:
    """One trial (module level, so that worker processes and clusters can run it)."""
    return _trial_bench(task.profile_text, task.seed, lambda bench: _graded(bench, task))


def settle_ms(design: str | Path, preset: str) -> float:
    """The trial twins' display settle time, measured once (the display's and camera's timing
    are the profile's, the same in every trial; each bench would measure it again)."""
    text = trial_profile(design, preset, Tolerances())
    return 1e3 * _trial_bench(text, 0, lambda bench: bench.settle_time())


def _centre(bench: Bench) -> tuple[float, float] | None:
    """Centre the screen's image as the alignment does; None when the mount cannot (a decentre
    beyond its travel): the trial goes on uncentred and its coverage says so."""
    try:
        centre_screen(bench, screen_camera_for_bench(bench))
    except (HardwareError, RetinaError):
        return None
    return tuple(float(bench.stages[role].position_mm) for role in CENTRING_ROLES)


def _graded(bench: Bench, task: TrialTask) -> TrialResult:
    focus = _focus(bench)
    centring = _centre(bench)
    pitch_um = bench.camera.preset.pixel_pitch_mm * 1e3
    sigma = truth.spot_sigma_px(bench, _field_points(bench, FIELD_FRACTIONS))
    calibration_p99 = compensated_p99 = None
    if task.calibrate:
        run = calibrate_bench(bench, profile="tolerance trial", patterns=TRIAL_PATTERNS)
        calibration_p99 = run.calibration.statistics["residual_arcsec"]["p99"]
        checked = validate_bench(bench, run.calibration, "subpixel", VALIDATION_POINTS)
        compensated_p99 = checked.statistics["error_arcsec"]["p99"]
    elements = len(bench.optics.relay.parts) + len(bench.optics.collimator.parts)
    return TrialResult(
        seed=task.seed,
        focus_mm=focus,
        centring_mm=centring,
        spot_rms_um=tuple(float(s) for s in sigma * np.sqrt(2.0) * pitch_um),
        coverage=_coverage(bench),
        calibration_p99_arcsec=calibration_p99,
        compensated_p99_arcsec=compensated_p99,
        drawn=_drawn(bench, task.tolerances, elements),
    )


@dataclass(frozen=True)
class ToleranceReport:
    design: str
    objective_mm: float
    camera_preset: str
    tolerances: Tolerances
    nominal: TrialResult
    trials: list[TrialResult]
    cancelled: bool
    runtime_s: float

    def summary(self) -> dict[str, dict[str, float]]:
        """Percentiles (10, 50, 90, 100) of each figure over the trials, and the nominal's."""
        out = {}
        for name in METRICS:
            values = np.array([t.metric(name) for t in self.trials], dtype=float)
            values = values[np.isfinite(values)]
            if not len(values):
                continue
            p10, p50, p90, p100 = np.percentile(values, [10, 50, 90, 100])
            out[name] = {
                "p10": float(p10),
                "p50": float(p50),
                "p90": float(p90),
                "max": float(p100),
                "nominal": self.nominal.metric(name),
            }
        return out

    def sensitivity(self) -> list[dict[str, Any]]:
        """Per tolerance and figure: the least-squares slope of the figure on the drawn size
        (RMS fraction of the tolerance), the figure's change for one standard deviation of
        that draw, and its share of the figure's variance; rows by share, largest first."""
        names = [n for n in self.tolerances.as_dict() if getattr(self.tolerances, n) > 0]
        if len(self.trials) < max(MIN_SENSITIVITY_TRIALS, len(names) + 2):
            return []
        drawn = np.array([[t.drawn[n] for n in names] for t in self.trials])
        rows = []
        for metric in METRICS:
            y = np.array([t.metric(metric) for t in self.trials])
            keep = np.isfinite(y)
            if keep.sum() < len(names) + 2 or np.var(y[keep]) == 0:
                continue
            x = drawn[keep]
            design = np.column_stack([np.ones(len(x)), x])
            slope = np.linalg.lstsq(design, y[keep], rcond=None)[0][1:]
            spread = x.std(axis=0)
            share = (slope * spread) ** 2 / np.var(y[keep])
            rows += [
                {
                    "figure": metric,
                    "tolerance": name,
                    "value": float(getattr(self.tolerances, name)),
                    "slope_per_tolerance": float(b),
                    "effect_per_sigma": float(b * s),
                    "share": float(f),
                }
                for name, b, s, f in zip(names, slope, spread, share, strict=True)
            ]
        return sorted(rows, key=lambda row: (METRICS.index(row["figure"]), -row["share"]))

    def to_json(self) -> dict[str, Any]:
        return {
            **document_header("tolerance-analysis", TOLERANCE_FORMAT_VERSION),
            "design": self.design,
            "objective_mm": self.objective_mm,
            "camera_preset": self.camera_preset,
            "tolerances": self.tolerances.as_dict(),
            "trials_run": len(self.trials),
            "cancelled": self.cancelled,
            "runtime_s": self.runtime_s,
            "summary": self.summary(),
            "sensitivity": self.sensitivity(),
            "nominal": asdict(self.nominal),
            "trials": [asdict(t) for t in self.trials],
            "method": __doc__.split("\n\n")[1].replace("\n", " "),
        }


def tolerance_analysis(
    design: str | Path,
    objective_mm: float,
    trials: int,
    tolerances: Tolerances | None = None,
    first_seed: int = 1,
    calibrate: bool = True,
    scheduler: Any = None,
    workers: int = 1,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> ToleranceReport:
    """The nominally mounted twin (every tolerance 0, the other hidden error sources of seed
    first_seed) and `trials` Monte Carlo trials (seeds first_seed, first_seed + 1, ...),
    here, on `workers` local processes or on a Dask cluster (`scheduler`); `progress` hears
    each finished trial, a set `cancel` stops the run (the finished trials are kept);
    `tolerances` None: the defaults."""
    if not 1 <= trials <= 100_000:
        raise RetinaError(f"trials must be in 1..100000, got {trials}")
    if not 1 <= workers <= 256:
        raise RetinaError(f"workers must be in 1..256, got {workers}")
    tolerances = tolerances or Tolerances()
    preset = preset_for_objective(objective_mm)
    settle = settle_ms(design, preset)
    text = trial_profile(design, preset, tolerances, settle)
    # the reference: the same twin mounted perfectly (the error sources no mounting causes, the
    # display's and the air's, drawn as in the trials)
    perfect = Tolerances(**dict.fromkeys(tolerances.as_dict(), 0.0))
    reference = trial_profile(design, preset, perfect, settle)
    tasks = [TrialTask(reference, perfect, first_seed, calibrate)]
    tasks += [TrialTask(text, tolerances, first_seed + k, calibrate) for k in range(trials)]
    started = time.monotonic()
    finished = [0]

    def done(_number: int, _result: TrialResult) -> None:
        finished[0] += 1
        if progress is not None:
            elapsed = time.monotonic() - started
            left = elapsed / finished[0] * (len(tasks) - finished[0])
            progress(
                finished[0] / len(tasks),
                f"{finished[0]} of {len(tasks)} trials (nominal included), about {left:.0f} s left",
            )

    results, cancelled = map_tasks(run_trial, tasks, done, cancel, scheduler, workers)
    if results[0] is None:
        raise RetinaError("the tolerance analysis was cancelled before its nominal trial ended")
    return ToleranceReport(
        design=str(design),
        objective_mm=float(objective_mm),
        camera_preset=preset,
        tolerances=tolerances,
        nominal=results[0],
        trials=[r for r in results[1:] if r is not None],
        cancelled=cancelled,
        runtime_s=time.monotonic() - started,
    )
