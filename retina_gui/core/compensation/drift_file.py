"""The drift file of a thermal stability run (paper section 5.4): its settings, the calibration it
keeps fixed, the samples so far and, once complete, the fit. A run rewrites it whole after every
sample ("complete": false until the fit), so a stopped run can be resumed from it.

Sample times are written from the first sample (`time_s`); `start_time_s` is that first sample's
time on the probe's clock (unix seconds on hardware, simulated seconds on the twin).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.compensation.thermal import DriftFit, DriftSample
from retina_gui.core.compensation.validation import MAX_POINTS, MIN_POINTS
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import check_document, document_header, read_header
from retina_gui.core.storage.paths import data_dir
from retina_gui.core.storage.schema import Fields, read_json

DRIFT_KIND = "retina-drift"
DRIFT_FORMAT_VERSION = 1
DRIFT_MODES = ("subpixel", "pixelic")
MIN_SAMPLES = 3  # a drift fit needs at least 3 samples
MAX_SAMPLES = 10_000
MAX_INTERVAL_S = 7 * 86400.0  # a week
ADVICE = "start a new drift run"


@dataclass(frozen=True)
class DriftSettings:
    """What a drift run takes: how many samples, how far apart, and each sample's validation."""

    samples: int
    interval_s: float
    mode: str = "subpixel"
    points: int = 300

    def check(self) -> None:
        """RetinaError naming the first setting out of the range `retina drift` accepts."""
        if not MIN_SAMPLES <= self.samples <= MAX_SAMPLES:
            raise RetinaError(
                f"the number of samples must be an integer from {MIN_SAMPLES} to {MAX_SAMPLES} "
                f"(a drift fit needs at least {MIN_SAMPLES} samples), got {self.samples}"
            )
        if not (math.isfinite(self.interval_s) and 0.0 < self.interval_s <= MAX_INTERVAL_S):
            raise RetinaError(
                f"the interval must be a number from 0 to {MAX_INTERVAL_S:g} s (a week), excluding "
                f"0, got {self.interval_s:g}"
            )
        if self.mode not in DRIFT_MODES:
            raise RetinaError(f"the mode must be one of {', '.join(DRIFT_MODES)}, got {self.mode}")
        if not MIN_POINTS <= self.points <= MAX_POINTS:
            raise RetinaError(
                f"the number of targets must be an integer from {MIN_POINTS} to {MAX_POINTS} (at "
                f"least {MIN_POINTS} targets for robust association and percentiles), got "
                f"{self.points}"
            )


@dataclass(frozen=True)
class DriftRecord:
    """A drift file read back: its settings, calibration fingerprint and samples (clock times)."""

    settings: DriftSettings
    calibration_sha256: str
    samples: list[DriftSample]
    complete: bool
    warnings: list[str]


def calibration_temperature(calibration: Calibration, name: str | Path) -> float:
    """The temperature the calibration `name` was taken at: the drift fit's reference."""
    temperature_c = calibration.metadata.get("temperature_c")
    if not isinstance(temperature_c, int | float) or not math.isfinite(temperature_c):
        raise RetinaError(f"{name} records no temperature_c: recalibrate with `retina calibrate`")
    return float(temperature_c)


def calibration_sha256(calibration: Calibration) -> str:
    """A fingerprint of the calibration's content: a run resumes with the same calibration only."""
    text = json.dumps(calibration.to_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def drift_document(
    settings: DriftSettings,
    calibration: Calibration,
    samples: list[DriftSample],
    warnings: list[str],
    fit: DriftFit | None = None,
) -> dict:
    """The drift file's content (what `retina drift` prints), complete when `fit` is given."""
    start = samples[0].time_s if samples else 0.0
    document = {
        "complete": fit is not None,
        "settings": {
            "samples": settings.samples,
            "interval_s": settings.interval_s,
            "mode": settings.mode,
            "points": settings.points,
        },
        "calibration": {
            "sha256": calibration_sha256(calibration),
            "temperature_c": calibration.metadata.get("temperature_c"),
            "time_utc": calibration.metadata.get("time_utc"),
        },
        "start_time_s": start,
        "samples": [
            {
                "time_s": s.time_s - start,
                "temperature_c": s.temperature_c,
                "mean_arcsec": s.mean_arcsec.tolist(),
                "std_arcsec": s.std_arcsec.tolist(),
                "points": s.points,
            }
            for s in samples
        ],
    }
    if fit is not None:
        document |= {
            "slope_arcsec_per_c": fit.slope_arcsec_per_c.tolist(),
            "offset_at_calibration_arcsec": fit.offset_at_calibration_arcsec.tolist(),
            "derivative_correlation": fit.derivative_correlation,
        }
    return document | {"warnings": warnings}


def write_drift(path: str | Path, document: dict) -> Path:
    """Write `document` (from drift_document) as the drift file `path`, whole or not at all."""
    header = document_header(DRIFT_KIND, DRIFT_FORMAT_VERSION)
    return write_text_atomic(path, json.dumps(header | document, indent=1))


def load_drift(path: str | Path) -> DriftRecord:
    """Read a drift file; RetinaError naming the file and the key on any problem."""
    path = Path(path)
    document = check_document(
        read_json(path, "drift file"), DRIFT_KIND, DRIFT_FORMAT_VERSION, path, "drift file", ADVICE
    )
    if "settings" not in document or "start_time_s" not in document:
        raise RetinaError(
            f"{path} records no run settings (written before runs could be resumed): {ADVICE}"
        )
    root = Fields(path, "", document, ADVICE)
    read_header(root)
    table = root.table("settings")
    settings = DriftSettings(
        table.get("samples", int),
        table.get("interval_s", float),
        table.get("mode", str),
        table.get("points", int),
    )
    table.done()
    try:
        settings.check()
    except RetinaError as error:
        raise RetinaError(f"{path}: 'settings': {error}; {ADVICE}") from None
    calibration = root.table("calibration")
    sha256 = calibration.get("sha256", str)
    calibration.get("temperature_c", (int, float, type(None)))
    calibration.get("time_utc", (str, type(None)))
    calibration.done()
    start = root.get("start_time_s", float)
    listed = root.sequence("samples")
    if len(listed.data) > settings.samples:
        raise RetinaError(
            f"{path}: 'samples': {len(listed.data)} of them, more than the {settings.samples} of "
            f"its settings; {ADVICE}"
        )
    samples = []
    for index in range(len(listed.data)):
        item = listed.table(index)
        samples.append(
            DriftSample(
                start + item.get("time_s", float),
                item.get("temperature_c", float),
                np.array(item.floats("mean_arcsec", 2)),
                np.array(item.floats("std_arcsec", 2)),
                item.get("points", int),
            )
        )
        item.done()
    complete = root.get("complete", bool)
    for key in ("slope_arcsec_per_c", "offset_at_calibration_arcsec"):
        root.floats(key, 2, None)
    root.get("derivative_correlation", float, None)
    warnings = list(root.sequence("warnings").data.values())
    if not all(isinstance(w, str) for w in warnings):
        raise root.bad_value("warnings", "must be a list of strings")
    root.done()
    return DriftRecord(settings, sha256, samples, complete, warnings)


def todays_drift_file(bench: str) -> Path:
    """Where a drift run of the bench profile `bench` (a name or .toml path) started today goes."""
    return data_dir() / "drift" / f"drift-{Path(bench).stem}-{time.strftime('%Y-%m-%d')}.json"
