"""The drift file written and read back, and a stopped drift run resumed from its samples."""

import json
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from fuzzing import fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

import retina_gui.core.compensation.thermal as thermal
from hardware.base import OperationCancelledError
from hardware.sim.clock import SimClock
from hardware.sim.probe import SimProbe
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.compensation.drift_file import (
    DriftSettings,
    calibration_sha256,
    drift_document,
    load_drift,
    write_drift,
)
from retina_gui.core.compensation.thermal import DriftSample, fit_drift, monitor_drift
from retina_gui.core.errors import RetinaError

from .synthetic import SyntheticFacility, camera_25mm, grid_los

HOUR_S = 3600.0
SETTINGS = DriftSettings(samples=5, interval_s=HOUR_S, mode="subpixel", points=100)


def calibration(temperature_c: float = 22.0) -> Calibration:
    los = grid_los(12)
    model, _ = fit_error_model(los, SyntheticFacility().forward(los), degree=2)
    metadata = {"temperature_c": temperature_c, "time_utc": "2024-05-01T08:00:00Z"}
    return Calibration(ScreenCamera(1920, 1200, -5661.0), camera_25mm(), model, metadata)


CALIBRATION = calibration()


def sample(time_s: float, celsius: float) -> DriftSample:
    return DriftSample(time_s, celsius, np.array([0.5, -0.25]) * celsius, np.array([0.6, 0.7]), 97)


def test_a_drift_file_reads_back_what_was_written(tmp_path):
    samples = [sample(1000.0 + HOUR_S * i, 22.0 + 0.5 * i) for i in range(4)]
    fit = fit_drift(samples, 22.0)
    document = drift_document(SETTINGS, CALIBRATION, samples, ["a warning"], fit)
    path = write_drift(tmp_path / "drift.json", document)
    saved = json.loads(path.read_text())
    assert saved["kind"] == "retina-drift" and saved["format_version"] == 1
    assert saved["complete"] is True and saved["start_time_s"] == 1000.0
    assert [s["time_s"] for s in saved["samples"]] == [0.0, HOUR_S, 2 * HOUR_S, 3 * HOUR_S]
    assert saved["slope_arcsec_per_c"] == pytest.approx([0.5, -0.25])
    record = load_drift(path)
    assert record.settings == SETTINGS and record.complete and record.warnings == ["a warning"]
    assert record.calibration_sha256 == calibration_sha256(CALIBRATION)
    assert calibration_sha256(calibration(22.5)) != record.calibration_sha256
    for read, taken in zip(record.samples, samples, strict=True):
        assert read.time_s == taken.time_s and read.temperature_c == taken.temperature_c
        assert np.array_equal(read.mean_arcsec, taken.mean_arcsec) and read.points == 97


def test_a_drift_file_without_its_settings_is_refused_with_the_fix(tmp_path):
    path = tmp_path / "old.json"
    document = drift_document(SETTINGS, CALIBRATION, [sample(0.0, 22.0)], [])
    del document["settings"]
    write_drift(path, document)
    with pytest.raises(RetinaError, match="records no run settings.*start a new drift run"):
        load_drift(path)


class FakeValidation:
    """validate_bench on a probe-only bench: the error follows the probe's temperature."""

    def __init__(self, probe):
        self.probe, self.calls = probe, 0

    def __call__(self, bench, calibration, mode, n_points, allow_other_bench=False):
        self.calls += 1
        celsius = self.probe.read().celsius
        error = np.tile([0.1 * (celsius - 22.0), -0.05 * (celsius - 22.0)], (n_points, 1))
        return SimpleNamespace(error_px=error, statistics={"camera_ifov_arcsec": 10.0})


@pytest.fixture
def probe_bench(monkeypatch):
    clock = SimClock("manual", start_s=500.0)
    probe = SimProbe("probe", 22.0, 1.5, 86400.0, clock)
    validation = FakeValidation(probe)
    monkeypatch.setattr(thermal, "validate_bench", validation)
    monkeypatch.setattr(thermal, "check_calibration_bench", lambda *a: [])
    return SimpleNamespace(probe=probe, clock=clock, validation=validation)


def run(bench, previous=(), stop_after=None, kept=None):
    """monitor_drift on the probe bench; `stop_after` samples it is stopped, `kept` hears them."""
    cancel = threading.Event()

    def on_sample(samples):
        if kept is not None:
            kept[:] = samples
        if len(samples) == stop_after:
            cancel.set()

    return monitor_drift(
        bench,
        CALIBRATION,
        SETTINGS.samples,
        SETTINGS.interval_s,
        wait=bench.clock.advance,
        n_points=SETTINGS.points,
        cancel=cancel,
        on_sample=on_sample,
        previous=previous,
    )


def test_a_stopped_run_resumed_from_its_samples_is_the_run_it_would_have_been(probe_bench):
    kept = []
    with pytest.raises(OperationCancelledError, match="after 2 samples"):
        run(probe_bench, stop_after=2, kept=kept)
    resumed = run(probe_bench, previous=list(kept))
    assert probe_bench.validation.calls == 5 and resumed[:2] == kept
    times = [s.time_s for s in resumed]
    assert times == pytest.approx([500.0 + HOUR_S * i for i in range(5)], abs=1e-6)


def test_resume_waits_for_the_rest_of_the_interval_or_samples_at_once_when_it_passed(probe_bench):
    bench = probe_bench
    start = bench.clock.now()
    previous = [sample(start, 22.0), sample(start + HOUR_S, 22.5)]
    bench.clock.advance(HOUR_S + 600.0)  # stopped 10 min after the second sample
    resumed = run(bench, previous=previous)
    assert bench.validation.calls == 3  # only the missing samples were taken
    assert resumed[:2] == previous
    times = [s.time_s - start for s in resumed]
    assert times == pytest.approx([0.0, HOUR_S, 2 * HOUR_S, 3 * HOUR_S, 4 * HOUR_S], abs=1e-6)
    # the offsets follow the probe: 1" a degree in x at the camera's 10" per px
    expected_x = [1.0 * (s.temperature_c - 22.0) for s in resumed[2:]]
    assert [s.mean_arcsec[0] for s in resumed[2:]] == pytest.approx(expected_x)

    late = [sample(start, 22.0), sample(start + HOUR_S, 22.5)]
    bench.clock.advance(10 * HOUR_S)  # resumed long after the next sample was due
    now = bench.clock.now()
    resumed = run(bench, previous=late)
    assert resumed[2].time_s == pytest.approx(now)
    assert np.diff([s.time_s for s in resumed[2:]]).tolist() == [HOUR_S, HOUR_S]


def test_resume_refuses_more_samples_than_the_run_takes(probe_bench):
    with pytest.raises(RetinaError, match="6 samples were taken already, more than 5"):
        run(probe_bench, previous=[sample(float(i), 22.0) for i in range(6)])


VALID = drift_document(
    SETTINGS,
    CALIBRATION,
    [sample(1000.0 + HOUR_S * i, 22.0 + 0.5 * i) for i in range(4)],
    [],
    fit_drift([sample(1000.0 + HOUR_S * i, 22.0 + 0.5 * i) for i in range(4)], 22.0),
) | {"kind": "retina-drift", "format_version": 1}
MUTANTS = st.one_of(
    text_mutants(json.dumps(VALID, indent=1).encode()),
    tree_mutants(VALID, lambda tree: json.dumps(tree).encode()),
)


def sane(record) -> None:
    record.settings.check()
    assert len(record.samples) <= record.settings.samples
    for s in record.samples:
        assert np.all(np.isfinite(s.mean_arcsec)) and np.isfinite(s.time_s)


@given(MUTANTS)
@fuzz_settings(300)
def test_a_spoilt_drift_file_is_refused_naming_it_or_read_sane(data):
    from fuzzing import assert_held

    assert_held("drift.json", data, load_drift, sane)
