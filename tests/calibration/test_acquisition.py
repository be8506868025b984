"""Acquisition on the simulated bench: progress, cancel, resume, retry on a lost device."""

import threading
from contextlib import closing

import numpy as np
import pytest

from hardware.base import DeviceLostError, OperationCancelledError
from hardware.profile import load_bench
from retina_gui.core.calibration.acquisition import DisplayJob, acquire, auto_expose
from retina_gui.core.calibration.patterns import pattern_frame
from retina_gui.core.errors import RetinaError


@pytest.fixture
def bench():
    bench = load_bench("sim", seed=4)
    bench.camera.set_exposure(3000.0)  # the dots' peaks below the full well (clipped: rejected)
    yield bench
    bench.close()


def jobs(count: int = 3) -> list[DisplayJob]:
    result = []
    for index in range(count):
        x, y = np.meshgrid(np.arange(700, 1200, 60) + 7 * index, np.arange(300, 900, 60))
        dots = np.column_stack([x.ravel(), y.ravel()])
        result.append(DisplayJob(f"job-{index}", pattern_frame(dots, 1920, 1200, 255)))
    return result


class FlakyCamera:
    """Delegates to a camera but loses the device on the first `failures` grabs."""

    def __init__(self, camera, failures: int) -> None:
        self._camera, self.failures, self.grabs = camera, failures, 0

    def __getattr__(self, name):
        return getattr(self._camera, name)

    def grab(self, timeout_s: float = 5.0):
        self.grabs += 1
        if self.grabs <= self.failures:
            raise DeviceLostError("camera unplugged")
        return self._camera.grab(timeout_s)


def test_every_job_is_acquired_with_progress(bench):
    seen = []
    captures = acquire(
        bench, jobs(), progress=lambda done, total, name: seen.append((done, total, name))
    )
    assert seen == [(1, 3, "job-0"), (2, 3, "job-1"), (3, 3, "job-2")]
    assert all(len(c.spots) == 90 for c in captures)
    assert captures[1].spots.xy_px[:, 0].min() != captures[0].spots.xy_px[:, 0].min()


def test_cancel_then_resume_acquires_only_what_is_missing(bench, tmp_path):
    cancel = threading.Event()
    with pytest.raises(OperationCancelledError, match="resume"):
        acquire(bench, jobs(), tmp_path, progress=lambda done, *_: cancel.set(), cancel=cancel)
    assert sorted(p.name for p in tmp_path.glob("job-*.npz")) == ["job-0.npz"]
    shown_before = bench.display.frame_counter
    captures = acquire(bench, jobs(), tmp_path)
    assert bench.display.frame_counter - shown_before == 2  # job-0 came from the session
    first = acquire(bench, jobs(), tmp_path)[0]
    assert np.array_equal(first.spots.xy_px, captures[0].spots.xy_px)


def test_a_corrupt_capture_is_set_aside_and_acquired_again_as_it_was(bench, tmp_path):
    first = acquire(bench, jobs(), tmp_path)
    capture = tmp_path / "job-1.npz"
    capture.write_bytes(capture.read_bytes()[:200])  # cut short
    with closing(load_bench("sim", seed=4)) as again:  # as a new process would
        again.camera.set_exposure(bench.camera.exposure_us)
        shown_before = again.display.frame_counter
        captures = acquire(again, jobs(), tmp_path)
        assert again.display.frame_counter - shown_before == 1  # job-1 alone
    assert (tmp_path / "job-1.corrupt").exists()
    assert np.array_equal(captures[1].spots.xy_px, first[1].spots.xy_px)  # the same capture


def test_a_session_of_other_patterns_is_refused(bench, tmp_path):
    acquire(bench, jobs(2), tmp_path)
    with pytest.raises(RetinaError, match="different acquisition"):
        acquire(bench, jobs(3), tmp_path)


def test_frames_are_saved_when_asked(bench, tmp_path):
    acquire(bench, jobs(1), tmp_path, save_frames=True)
    with np.load(tmp_path / "job-0.frame.npz", allow_pickle=False) as data:
        assert data["data"].shape == (1536, 2048) and int(data["format_version"]) == 1


def test_a_lost_camera_is_retried_once(bench):
    bench.camera = FlakyCamera(bench.camera, failures=1)
    assert len(acquire(bench, jobs(1))[0].spots) == 90
    bench.camera = FlakyCamera(bench.camera._camera, failures=2)
    with pytest.raises(DeviceLostError):
        acquire(bench, jobs(1))


def test_auto_exposure_brings_spots_below_saturation(bench):
    bench.camera.set_exposure(bench.camera.exposure_range_us[1] / 10)
    exposure = auto_expose(bench, jobs(1)[0].frame)
    captures = acquire(bench, jobs(1))
    peak = captures[0].spots.peak_dn.max()
    assert exposure == bench.camera.exposure_us
    assert 0.4 * 4095 < peak < 4095


def test_an_interrupted_calibration_resumes_with_the_session_exposure(bench, tmp_path):
    from retina_gui.core.calibration.pipeline import calibrate_bench

    cancel = threading.Event()

    def stop_after_two(done, total, name):
        if done == 2:
            cancel.set()

    with pytest.raises(OperationCancelledError):
        calibrate_bench(bench, session_dir=tmp_path, progress=stop_after_two, cancel=cancel)
    exposure = bench.camera.exposure_us
    bench.camera.set_exposure(exposure / 3)  # a resumed session must not re-expose
    shown = bench.display.frame_counter
    run = calibrate_bench(bench, session_dir=tmp_path)
    assert bench.camera.exposure_us == exposure
    assert bench.display.frame_counter - shown == run.calibration.metadata["patterns"] - 2
    assert run.calibration.statistics["residual_arcsec"]["p99"] <= 5.0


def test_a_session_directory_has_one_writer(bench, tmp_path):
    from retina_gui.core.storage.lock import DirectoryBusyError, directory_lock

    session = tmp_path / "session"
    busy = pytest.raises(DirectoryBusyError, match="in use by another calibration acquisition")
    with directory_lock(session, "another calibration acquisition"), busy:
        acquire(bench, jobs(2), session)
    assert not list(session.glob("*.npz"))  # the refused run wrote nothing
    assert len(acquire(bench, jobs(2), session)) == 2  # once free, it runs
    assert not (session / ".retina.lock").exists()
