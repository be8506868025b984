"""Display-to-camera timing: the twin's refresh and panel latency, the blink measurement graded
against the twin's truth, and the settle time that keeps every grab pure."""

import dataclasses
import json
import signal
import threading

import numpy as np
import pytest

from hardware.base import HardwareError, OperationCancelledError, ProfileError
from hardware.config import resource_file
from hardware.latency import measure_latency
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.cli import bench as bench_cli
from retina_gui.cli import main
from retina_gui.core.calibration.acquisition import show_and_grab

SIM = resource_file("benches", "sim").read_text().replace('clock = "realtime"', 'clock = "manual"')
# a 200 frames/s camera (1 ms exposure, 2 ms readout: a 5 ms grab period), the panel 30 ms late
FAST_CAMERA = "frame_rate_hz = 200.0\nreadout_ms = 2.0\n"
FAST_DISPLAY = "latency_ms = 30.0\n"
WORST_DEFAULT_S = 1 / 60 + 0.010  # shown just after a 60 Hz tick, lit 10 ms after the next one


def profile(tmp_path, display="", camera="", name="bench.toml"):
    text = SIM.replace("[display]\n", "[display]\n" + display, 1)
    if camera:
        text = text.replace("exposure_us = 10000.0", "exposure_us = 1000.0")
    path = tmp_path / name
    path.write_text(text.replace("[camera]\n", "[camera]\n" + camera, 1))
    return str(path)


@pytest.fixture(scope="module")
def fast_bench(tmp_path_factory):
    bench = load_bench(profile(tmp_path_factory.mktemp("fast"), FAST_DISPLAY, FAST_CAMERA), seed=1)
    yield bench
    bench.close()


def dot(bench, x, y):
    frame = np.zeros((bench.display.height, bench.display.width), np.uint8)
    frame[y - 1 : y + 2, x - 1 : x + 2] = 255
    return frame


def test_the_blink_finds_the_twins_latency_within_one_camera_frame(fast_bench):
    report = measure_latency(fast_bench, trials=8)
    shown = report.shown_s
    true_s = np.array([truth.visible_from(fast_bench, s) for s in shown]) - shown
    assert report.frame_period_s == pytest.approx(0.005)
    # the true latency: the wait for the next 60 Hz tick plus the panel's 30 ms
    assert np.all((true_s > 0.030) & (true_s <= 0.030 + 1 / 60 + 1e-9))
    slack = report.latency_s - true_s  # each trial: at or above its truth, by under a frame
    assert np.all(slack >= -1e-9) and np.all(slack < report.frame_period_s)
    assert report.settle_s >= true_s.max()
    assert report.mixed_frames > 0  # some 1 ms exposures straddled the switch, and were seen
    summary = report.as_dict()
    assert summary["trials"] == 8 and summary["settle_ms"] == pytest.approx(report.settle_s * 1e3)
    assert summary["latency_ms"]["max"] == pytest.approx(report.latency_s.max() * 1e3)
    assert summary["latency_frames"]["max"] == report.frames.max() >= 7  # >= 31 ms at 5 ms
    assert "display_swap_ms" not in summary  # the twin's panel does not report swaps


def test_a_grab_straddling_a_switch_sees_both_frames_in_proportion(fast_bench):
    bench, camera = fast_bench, fast_bench.camera
    left, right = dot(bench, 700, 600), dot(bench, 1200, 600)
    where = np.rint(truth.screen_to_camera(bench, [[700.0, 600.0], [1200.0, 600.0]])).astype(int)
    dark = camera.preset.noise.dark_level_dn

    def fluxes():
        data = camera.grab().data.astype(np.float64) - dark
        return np.array([data[y - 15 : y + 16, x - 15 : x + 16].sum() for x, y in where])

    def lit(frame):  # shown, and lit on the panel long before the grab
        bench.display.show(frame)
        bench.wait(0.1)

    lit(left)
    pure_left = fluxes()
    lit(right)
    pure_right = fluxes()
    lit(left)
    shown = bench.clock.now()
    bench.display.show(right)
    switch = truth.visible_from(bench, shown)
    bench.clock.advance_to(switch - 0.25 * camera.exposure_us * 1e-6)  # a quarter before it
    mixed = fluxes()
    counters, shares = zip(*truth.last_exposed(bench), strict=True)
    assert counters == (bench.display.frame_counter - 1, bench.display.frame_counter)
    assert shares == pytest.approx((0.25, 0.75))
    assert mixed[0] == pytest.approx(0.25 * pure_left[0], rel=0.05)
    assert mixed[1] == pytest.approx(0.75 * pure_right[1], rel=0.05)


def test_with_the_measured_settle_time_every_grab_is_pure(tmp_path):
    bench = load_bench(profile(tmp_path), seed=2)  # the default timing: 60 Hz, 10 ms, 20 frames/s
    settle = bench.settle_time()
    frame_s = 1 / bench.camera.frame_rate_hz
    assert WORST_DEFAULT_S <= settle < WORST_DEFAULT_S + frame_s
    rng = np.random.default_rng(5)
    scenes = [dot(bench, x, 600) for x in range(640, 1280, 32)]  # 20 scenes, a new one each frame

    def grabbed_pure(settle_s=None) -> list[bool]:
        pure = []
        for scene in scenes:
            bench.wait(rng.uniform(0.0, frame_s))  # shown at every phase of refresh and frame
            show_and_grab(bench, scene, settle_s)
            pure.append(truth.last_exposed(bench) == ((bench.display.frame_counter, 1.0),))
        return pure

    assert all(grabbed_pure())
    assert not any(grabbed_pure(settle_s=0.0))  # grabbed at once: the previous scene or a mix
    bench.close()


def test_the_profile_sets_the_settle_time_or_leaves_it_to_the_measurement(tmp_path):
    bench = load_bench(profile(tmp_path, "settle_ms = 40\n"), seed=1)
    assert bench.settle_s == pytest.approx(0.040) and bench.settle_time() == pytest.approx(0.040)
    before = bench.clock.now()
    bench.show(dot(bench, 960, 600))
    assert bench.clock.now() - before == pytest.approx(0.040)  # waited on the simulated clock
    assert load_bench(profile(tmp_path, 'settle_ms = "auto"\n'), seed=1).settle_s is None
    for bad in ("-5", '"soon"', "true"):
        with pytest.raises(ProfileError, match="settle_ms"):
            load_bench(profile(tmp_path, f"settle_ms = {bad}\n"), seed=1)


def test_a_camera_that_sees_nothing_of_the_markers_is_a_clear_error(fast_bench):
    bench = fast_bench
    kept = bench.display.current_frame()
    bench.display.set_brightness(1e-3)
    bench.camera.set_exposure(20.0)
    try:
        with pytest.raises(HardwareError, match="sees nothing of the latency markers"):
            measure_latency(bench, trials=4)
    finally:
        bench.display.set_brightness(1.0)
        bench.camera.set_exposure(1000.0)
    assert np.array_equal(bench.display.current_frame(), kept)  # shown again


def test_the_measurement_reports_progress_and_stops_when_cancelled(fast_bench):
    cancel, seen = threading.Event(), []

    def progress(done, total):
        seen.append((done, total))
        if done == 2:
            cancel.set()

    with pytest.raises(OperationCancelledError, match="after 2 of 12 trials"):
        measure_latency(fast_bench, trials=12, progress=progress, cancel=cancel)
    assert seen == [(1, 12), (2, 12)]


def test_the_cli_reports_the_latency_and_ctrl_c_stops_it(tmp_path, capsys, monkeypatch):
    argv = ["bench", "latency", "--bench", profile(tmp_path), "--seed", "1", "--trials", "3"]
    assert main([*argv, "--json"]) == 0
    out, err = capsys.readouterr()
    report = json.loads(out)  # the default twin: pure on the second frame, 50 ms after show()
    assert report["trials"] == 3 and report["frame_period_ms"] == pytest.approx(50.0)
    assert report["latency_ms"] == pytest.approx({"p50": 50.0, "p99": 50.0, "max": 50.0})
    assert report["latency_frames"]["max"] == 2 and report["settle_ms"] == pytest.approx(50.0)
    assert report["profile_settle_ms"] == "auto" and "latency: 3/3 trials" in err

    handler = signal.getsignal(signal.SIGINT)

    def interrupted(done, total):  # Ctrl-C during the first trial's report
        signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(bench_cli, "_latency_progress", interrupted)
    assert main(argv) == 2
    assert "cancelled after 1 of 3 trials" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is handler  # the usual Ctrl-C again


class SwapReporting:
    """The twin's panel reporting its refresh tick as the frame's swap, as the Qt driver reports
    when its window drew a frame."""

    def __init__(self, display):
        self._display = display

    def __getattr__(self, name):
        return getattr(self._display, name)

    def show(self, frame):
        shown = self._display.clock.now()
        self._display.show(frame)
        self.last_swap_time = self._display.visible_from(shown) - self._display.latency_s
        self.swapped_frame = self._display.frame_counter


def test_a_driver_reporting_its_swaps_splits_the_displays_share_off(fast_bench):
    bench = dataclasses.replace(fast_bench, display=SwapReporting(fast_bench.display))
    report = measure_latency(bench, trials=3)
    assert np.all((report.swap_s > 0) & (report.swap_s <= 1 / 60 + 1e-9))  # the refresh wait
    assert np.all(report.latency_s - report.swap_s >= 0.030)  # the panel's 30 ms come after
    assert report.as_dict()["display_swap_ms"]["max"] == pytest.approx(report.swap_s.max() * 1e3)


class StuckAfter(SwapReporting):
    """The twin's panel freezing after its first `shows` frames (a hung video link)."""

    def __init__(self, display, shows):
        super().__init__(display)
        self.shows = shows

    def show(self, frame):
        self.shows -= 1
        if self.shows >= 0:
            self._display.show(frame)


def test_a_display_that_stops_changing_is_a_clear_error_after_a_few_frames(tmp_path):
    slow = load_bench(profile(tmp_path, camera="frame_rate_hz = 2.0\n"), seed=1)  # 0.5 s frames
    stuck = dataclasses.replace(slow, display=StuckAfter(slow.display, 2))  # the references' two
    before = slow.clock.now()
    with pytest.raises(HardwareError, match="no frame held only the new latency marker within 4 s"):
        measure_latency(stuck, trials=2)
    # the references (2 x (0.5 s wait + 2 frames)), the dither (< 1 frame), then 4 s and a frame
    assert slow.clock.now() - before <= 3.0 + 0.5 + 4.0 + 0.5
