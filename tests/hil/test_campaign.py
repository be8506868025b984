"""HIL campaigns on the simulated bench: star fields and Moon scenes, logged, resumed, measured."""

import json
import re
import threading
from contextlib import closing

import numpy as np
import pytest
import tifffile

from hardware.base import DeviceLostError, OperationCancelledError
from hardware.profile import load_bench
from hardware.sim import truth
from retina_gui.cli import main
from retina_gui.core.calibration.bench_match import OtherBenchError, check_calibration_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.compensation.health import HEALTH_POINTS, CalibrationHealthError, check_health
from retina_gui.core.compensation.pixelic import upstream_screen_px
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import (
    campaign_spec_from_dict,
    load_campaign_spec,
    read_log,
    run_campaign,
)
from retina_gui.core.hil.campaign.scene import draw_stars, frame_stars
from retina_gui.core.hil.stars import star_errors
from retina_gui.core.storage.frames import load_frame_tiff

pytestmark = pytest.mark.slow

SEED = 1
# the full calibration of the seed-1 bench (as tests/calibration/test_sim_end_to_end.py), so the
# paper's sub-pixel bound applies as is: 99 % of the star errors within 8 arcsec (section 5.3;
# the traced twin's faint stars on its wider edge spots measure 7.3 on seed 1)
SUBPIXEL_P99_ARCSEC = 8.0


def star_spec(frames: int, **changes) -> dict:
    spec = {"format_version": 1, "kind": "stars", "frames": frames, "seed": 5}
    spec["stars"] = {"n_stars": 150, "magnitudes": [2.0, 5.0], "min_separation_px": 20.0}
    return spec | changes


@pytest.fixture(scope="module")
def calibration():
    bench = load_bench("sim", seed=SEED)
    try:
        return calibrate_bench(bench, "sim").calibration
    finally:
        bench.close()


@pytest.fixture
def bench():
    bench = load_bench("sim", seed=SEED)
    yield bench
    bench.close()


def count_grabs(monkeypatch, bench, lose_from: int | None = None) -> list[int]:
    """Count camera grabs; from grab number `lose_from` on, the camera is lost."""
    grab, calls = bench.camera.grab, []

    def counted(*args, **kwargs):
        calls.append(1)
        if lose_from is not None and len(calls) >= lose_from:
            raise DeviceLostError("simulated camera unplugged")
        return grab(*args, **kwargs)

    monkeypatch.setattr(bench.camera, "grab", counted)
    return calls


def record_exposed(monkeypatch, bench) -> list[bool]:
    """For each camera grab: whether it held only the frame shown last (the twin's truth)."""
    grab, pure = bench.camera.grab, []

    def recorded(*args, **kwargs):
        frame = grab(*args, **kwargs)
        pure.append(truth.last_exposed(bench) == ((bench.display.frame_counter, 1.0),))
        return frame

    monkeypatch.setattr(bench.camera, "grab", recorded)
    return pure


def test_a_campaign_with_the_measured_settle_time_never_grabs_a_mixed_frame(
    bench, calibration, tmp_path, monkeypatch
):
    settle = bench.settle_time()  # measured: [display] settle_ms is "auto"
    assert settle >= 1 / 60 + 0.010  # the twin's worst case: a 60 Hz tick and 10 ms of panel
    pure = record_exposed(monkeypatch, bench)
    run_campaign(bench, calibration, campaign_spec_from_dict(star_spec(3)), tmp_path / "settled")
    assert len(pure) >= 3 and all(pure)  # the health check's, the auto exposure's, each frame's
    pure.clear()
    spec = campaign_spec_from_dict(star_spec(1, exposure_us=2000.0, settle_s=0.0))
    run_campaign(bench, calibration, spec, tmp_path / "at-once")
    # the health check still waits the bench's settle time; the frame, grabbed at once, holds
    # the previous scene or a mix
    assert all(pure[:-1]) and pure[-1] is False


def test_subpixel_star_campaign_is_logged_saved_and_within_the_papers_bound(
    bench, calibration, tmp_path
):
    spec = campaign_spec_from_dict(star_spec(3))
    done = []
    result = run_campaign(bench, calibration, spec, tmp_path, progress=lambda *p: done.append(p))
    assert done == [(1, 3), (2, 3), (3, 3)]
    log, redone = read_log(tmp_path)
    assert redone == [] and sorted(log) == [0, 1, 2]
    assert result.frames == 3 and result.failed_frames == []
    misses = []
    assert len((tmp_path / "frames.jsonl").read_text().splitlines()) == 3
    for index, entry in log.items():
        data, meta = load_frame_tiff(tmp_path / entry["camera_frame"])
        assert data.dtype == np.uint16 and meta["campaign_frame"] == index
        assert meta["scene"] == "stars" and meta["display_frame"] == f"display-{index:04d}.tif"
        # frame k's stars are drawn from (seed, k) alone
        field = draw_stars(calibration, spec, index)
        assert np.array_equal(meta["truth"]["screen_xy_px"], field.xy_px)
        assert np.allclose(meta["truth"]["los"], calibration.screen.los(field.xy_px))
        assert np.array_equal(meta["truth"]["magnitude"], field.magnitude)
        assert tifffile.imread(tmp_path / meta["display_frame"]).max() > 0
        stats = entry["statistics"]
        # every star measured but the brightest the exposure lets clip (2 % at most)
        assert stats["stars"] == len(field) > 120
        assert stats["matched"] + stats["saturated_stars"] == stats["stars"]
        assert stats["saturated_stars"] <= 0.02 * stats["stars"] and stats["unmatched_stars"] == 0
        # the saved frame measures as logged; its spots are where the twin puts the shown stars
        errors = star_errors(calibration, field, data, meta["bit_depth"])
        lost = {key: stats.pop(key) for key in ("stars_off_screen", "stars_off_camera")}
        assert errors.statistics == stats
        assert lost["stars_off_screen"] == frame_stars(calibration, spec, index).off_screen
        shown = upstream_screen_px(calibration, errors.targets_px)
        twin_px = truth.screen_to_camera(bench, shown)
        # (centroid noise: the field edge's spots are 3-5 px wide, its faint stars noisy)
        misses.append(np.linalg.norm(errors.spots_px - twin_px, axis=1))
    # over the 450 stars (one frame's p99 is its second worst of 150: 0.15-0.22 px on seed 1);
    # the faint stars' 3-5 px edge spots, 4.5 % wider since the centred margin enlarged the image
    assert np.percentile(np.concatenate(misses), 99) < 0.25
    everything = np.concatenate([log[k]["errors_arcsec"] for k in sorted(log)])
    assert result.errors_arcsec["p99"] == pytest.approx(np.percentile(everything, 99))
    assert result.errors_arcsec["max"] == everything.max()
    print(f"3-frame sub-pixel star campaign: {result.errors_arcsec}")
    assert result.errors_arcsec["p99"] <= SUBPIXEL_P99_ARCSEC
    assert result.frames_with_unmatched_stars == 0


def test_moon_campaign_measures_small_limb_errors(bench, calibration, tmp_path):
    spec = load_campaign_spec("resources/campaigns/moon.toml")
    spec = campaign_spec_from_dict(spec.to_dict() | {"frames": 2})
    result = run_campaign(bench, calibration, spec, tmp_path)
    assert result.frames == 2 and result.failed_frames == []
    ifov = calibration.statistics
    camera_px_per_screen_px = ifov["screen_ifov_arcsec"] / ifov["camera_ifov_arcsec"]
    for entry in result.per_frame:
        _, meta = load_frame_tiff(tmp_path / entry["camera_frame"])
        moon = meta["truth"]
        assert 0.6 <= moon["angular_radius_deg"] <= 1.0 and 0 <= moon["phase_angle_deg"] <= 60
        offset = np.subtract(moon["centre_px"], calibration.screen.centre_px)
        assert np.hypot(*offset) <= 40.0 + 1.0  # the ellipse centre is near the sphere's
        stats = entry["statistics"]
        print(f"Moon frame {entry['frame']}: {stats['abs_offset_px']}, {stats['centre_shift_px']}")
        # the compensation panel's bounds (tests/ui/test_compensation_panel.py: seed 1, phases
        # 0-90, mean offsets within +-0.07 camera px, p95 0.51-0.65): a fraction of a screen pixel
        assert stats["limb_points"] > 150
        assert abs(stats["mean_offset_px"]) < 0.15
        assert stats["abs_offset_px"]["p95"] < 0.6 * camera_px_per_screen_px
        assert np.hypot(*stats["centre_shift_px"]) < 0.4 * camera_px_per_screen_px
    assert result.errors_px["p95"] < 0.6 * camera_px_per_screen_px
    assert result.frames_with_unmatched_stars == 0


def test_cancel_then_resume_grabs_only_the_missing_frames(
    bench, calibration, tmp_path, monkeypatch
):
    spec = campaign_spec_from_dict(star_spec(3, stars={"n_stars": 60}))  # auto exposure
    cancel = threading.Event()
    grabs = count_grabs(monkeypatch, bench)
    with pytest.raises(OperationCancelledError, match="after 1 of 3 frames.*resume"):
        run_campaign(bench, calibration, spec, tmp_path, lambda done, _: cancel.set(), cancel)
    assert sorted(read_log(tmp_path)[0]) == [0] and len(grabs) > 1  # auto exposure, then frame 0
    exposure_us = json.loads((tmp_path / "campaign.json").read_text())["exposure_us"]

    grabs.clear()
    bench.camera.set_exposure(1000.0)
    result = run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    assert len(grabs) == 2  # frames 1 and 2 only, at the campaign's exposure
    assert bench.camera.exposure_us == pytest.approx(exposure_us)
    lines = [json.loads(line) for line in (tmp_path / "frames.jsonl").read_text().splitlines()]
    assert [line["frame"] for line in lines] == [0, 1, 2] and result.frames == 3

    other = campaign_spec_from_dict(star_spec(3, seed=6, stars={"n_stars": 60}))
    with pytest.raises(RetinaError, match="another spec"):
        run_campaign(bench, calibration, other, tmp_path)
    fewer = campaign_spec_from_dict(star_spec(2, stars={"n_stars": 60}))
    with pytest.raises(RetinaError, match="a campaign of 3 frames; run it with at least"):
        run_campaign(bench, calibration, fewer, tmp_path)
    grabs.clear()  # more frames extend it: frame 3 alone is acquired, as drawn from (seed, 3)
    more = campaign_spec_from_dict(star_spec(4, stars={"n_stars": 60}))
    extended = run_campaign(bench, calibration, more, tmp_path, health_ratio=None)
    assert extended.frames == 4 and len(grabs) == 1
    assert json.loads((tmp_path / "campaign.json").read_text())["spec"]["frames"] == 4
    assert [json.loads(line)["frame"] for line in (tmp_path / "frames.jsonl").open()] == [
        0,
        1,
        2,
        3,
    ]
    other_bench = load_bench("sim", seed=SEED + 1)
    with pytest.raises(RetinaError, match="another bench or calibration"):
        run_campaign(other_bench, calibration, more, tmp_path)
    other_bench.close()


def test_a_logged_frame_whose_file_is_gone_or_changed_is_acquired_again_identically(
    calibration, tmp_path, monkeypatch
):
    spec = campaign_spec_from_dict(star_spec(3, exposure_us=16000, stars={"n_stars": 60}))
    with closing(load_bench("sim", seed=SEED)) as bench:
        run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    first, _ = read_log(tmp_path)
    pixels = {k: load_frame_tiff(tmp_path / e["camera_frame"])[0] for k, e in first.items()}
    (tmp_path / "frame-0001.tif").unlink()
    changed = tmp_path / "display-0002.tif"
    data = changed.read_bytes()
    changed.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))  # same size, another checksum
    with closing(load_bench("sim", seed=SEED)) as bench:  # as a new process would
        grabs = count_grabs(monkeypatch, bench)
        result = run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    assert len(grabs) == 2 and result.frames == 3
    assert result.warnings == [
        "frame 1 is acquired again: frame-0001.tif is missing",
        "frame 2 is acquired again: display-0002.tif was changed since it was written (its "
        "checksum differs)",
    ]
    log, redone = read_log(tmp_path)
    assert redone == [] and sorted(log) == [0, 1, 2]
    for k, entry in log.items():  # the frames acquired again are the frames first acquired
        assert np.array_equal(load_frame_tiff(tmp_path / entry["camera_frame"])[0], pixels[k])
        assert entry["statistics"] == first[k]["statistics"]
    lines = (tmp_path / "frames.jsonl").read_text().splitlines()
    assert [json.loads(line)["frame"] for line in lines] == [0, 1, 2]


def test_frames_logged_without_their_manifest_are_refused(bench, calibration, tmp_path):
    spec = campaign_spec_from_dict(star_spec(2, exposure_us=16000, stars={"n_stars": 60}))
    run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    (tmp_path / "campaign.json").unlink()
    moon = load_campaign_spec("resources/campaigns/moon.toml")
    with pytest.raises(RetinaError, match=r"holds 2 logged frames but no campaign.json.*restore"):
        run_campaign(bench, calibration, moon, tmp_path, health_ratio=None)
    assert sorted(read_log(tmp_path)[0]) == [0, 1]  # nothing touched


def test_lost_camera_ends_the_run_and_keeps_the_frames(bench, calibration, tmp_path, monkeypatch):
    spec = campaign_spec_from_dict(star_spec(3, exposure_us=16000, stars={"n_stars": 60}))
    grabs = count_grabs(monkeypatch, bench, lose_from=2)  # frame 1 and its retry fail
    with pytest.raises(DeviceLostError, match="1 of 3 frames kept.*run it again"):
        run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    assert len(grabs) == 3 and sorted(read_log(tmp_path)[0]) == [0]
    monkeypatch.undo()
    assert run_campaign(bench, calibration, spec, tmp_path).frames == 3
    # a crash while writing the last line: that frame is acquired again, the others are kept
    log_path = tmp_path / "frames.jsonl"
    log_path.write_text(log_path.read_text()[:-40])
    grabs = count_grabs(monkeypatch, bench)
    result = run_campaign(bench, calibration, spec, tmp_path, health_ratio=None)
    assert result.frames == 3 and len(grabs) == 1
    assert [json.loads(line)["frame"] for line in log_path.read_text().splitlines()] == [0, 1, 2]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": "red"}, r"colour: unknown key; remove it"),
        ({"kind": "planet"}, r"kind: must be 'stars' or 'moon'"),
        ({"frames": -2}, r"frames: must be an integer >= 1, got -2"),
        ({"exposure_us": "fast"}, r"exposure_us: must be a number .* or 'auto'"),
        ({"stars": {"n_stars": "many"}}, r"stars.n_stars: must be an integer"),
        ({"stars": {"magnitudes": [6, 2]}}, r"stars.magnitudes: must be \[low, high\]"),
        ({"moon": {}}, r"moon: a \[moon\] table in a 'stars' campaign"),
    ],
)
def test_spec_errors_name_the_file_and_the_key(tmp_path, change, message):
    path = tmp_path / "bad.toml"
    document = star_spec(2) | change
    lines = [f"{k} = {json.dumps(v)}" for k, v in document.items() if not isinstance(v, dict)]
    for table, values in ((k, v) for k, v in document.items() if isinstance(v, dict)):
        lines += [f"[{table}]"] + [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RetinaError, match=f"bad.toml: {message}"):
        load_campaign_spec(path)


def test_example_specs_load():
    stars = load_campaign_spec("resources/campaigns/stars-subpixel.toml")
    moon = load_campaign_spec("resources/campaigns/moon.toml")
    assert (stars.kind, stars.compensation, stars.exposure_us) == ("stars", "subpixel", None)
    assert moon.kind == "moon" and moon.moon.shading == "lommel-seeliger"


def test_cli_json_campaign(calibration, tmp_path, capsys):
    calib = calibration.save(tmp_path / "calib.json")
    spec = tmp_path / "spec.toml"
    spec.write_text('format_version = 1\nkind = "stars"\nframes = 2\n[stars]\nn_stars = 80\n')
    argv = ["campaign", "--seed", str(SEED), "--calibration", str(calib), "--spec", str(spec)]
    assert main([*argv, "--out", str(tmp_path / "run"), "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["frames"] == 2 and [f["frame"] for f in result["per_frame"]] == [0, 1]
    assert result["errors_arcsec"]["p99"] <= SUBPIXEL_P99_ARCSEC
    assert "campaign: 1/2 frames" in err and "campaign: 2/2 frames" in err
    assert "warning" not in err and result["warnings"] == []  # the calibration's own bench
    spec.write_text('format_version = 1\nkind = "stars"\nframes = 0\n')
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    assert "retina campaign: " in capsys.readouterr().err


def test_a_calibration_of_another_seed_is_warned_about_and_fails_its_health_check(
    calibration, tmp_path, capsys, monkeypatch
):
    other = load_bench("sim", seed=SEED + 1)  # another facility: other hidden errors
    spec = campaign_spec_from_dict(star_spec(1, exposure_us=16000, stars={"n_stars": 60}))
    try:
        warnings = check_calibration_bench(calibration, other)
        grabs = count_grabs(monkeypatch, other)
        with pytest.raises(CalibrationHealthError, match="health check failed.*no frame") as error:
            run_campaign(other, calibration, spec, tmp_path / "run")
        health_grabs = len(grabs)
        assert not (tmp_path / "run" / "frames.jsonl").exists()
        assert not list((tmp_path / "run").glob("frame-*.tif"))
        summary = run_campaign(other, calibration, spec, tmp_path / "run", health_ratio=None)
    finally:
        other.close()
    assert 0 < health_grabs < 5 and len(grabs) == health_grabs + 1  # then the one frame
    p99 = float(re.search(r"p99 ([0-9.]+)″", str(error.value)).group(1))
    assert p99 > 100  # seed 1's facility errors on seed 2's bench: thousands of arcsec
    assert summary.warnings == warnings and len(warnings) == 1 and summary.health is None
    assert f"simulated bench seed {SEED} then, {SEED + 1} now" in warnings[0]
    assert "calibrate this bench or load its calibration" in warnings[0]
    calib = calibration.save(tmp_path / "calib.json")
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('format_version = 1\nkind = "stars"\nframes = 1\n[stars]\nn_stars = 60\n')
    argv = ["campaign", "--seed", str(SEED + 1), "--calibration", str(calib), "--spec"]
    argv += [str(spec_file), "--json"]
    assert main([*argv, "--out", str(tmp_path / "cli")]) == 2
    assert "health check failed" in capsys.readouterr().err
    assert main([*argv, "--out", str(tmp_path / "cli"), "--no-health-check"]) == 0
    out, err = capsys.readouterr()
    assert "retina campaign: warning: the calibration was taken on another bench" in err
    assert json.loads(out)["warnings"] == warnings


def test_the_health_check_passes_on_the_calibrated_bench(bench, calibration):
    health = check_health(bench, calibration)
    residual_p99 = calibration.statistics["residual_arcsec"]["p99"]
    assert health.ok and health.points >= 0.8 * HEALTH_POINTS
    assert health.limit_arcsec == pytest.approx(3 * residual_p99)
    assert health.p99_arcsec < 2 * residual_p99  # sub-pixel compensation p99 ~ the residual


def test_a_calibration_of_another_camera_is_refused_before_anything_is_written(
    calibration, tmp_path
):
    other = load_bench("sim-50mm", seed=SEED)
    spec = campaign_spec_from_dict(star_spec(1, exposure_us=16000, stars={"n_stars": 60}))
    try:
        with pytest.raises(
            OtherBenchError, match="camera 'simulated cam-25mm' then, 'simulated cam-50mm' now"
        ):
            run_campaign(other, calibration, spec, tmp_path / "run")
    finally:
        other.close()
    assert not (tmp_path / "run").exists()


def test_a_second_campaign_on_the_same_directory_is_refused_while_the_first_runs(
    calibration, tmp_path, capsys
):
    import subprocess
    import sys
    import time

    calib = calibration.save(tmp_path / "calib.json")
    spec = tmp_path / "spec.toml"
    spec.write_text('format_version = 1\nkind = "stars"\nframes = 6\n[stars]\nn_stars = 60\n')
    out = tmp_path / "run"
    argv = ["campaign", "--seed", str(SEED), "--calibration", str(calib), "--spec", str(spec)]
    argv += ["--out", str(out), "--json"]
    code = "import sys; from retina_gui.cli import main; sys.exit(main(sys.argv[1:]))"
    first = subprocess.Popen([sys.executable, "-c", code, *argv], stdout=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while not (out / ".retina.lock").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / ".retina.lock").exists(), "the first campaign never took its directory"
        assert main(argv) == 2  # the second run: refused, naming the holder
        err = capsys.readouterr().err
        assert f"is in use by a stars campaign (pid {first.pid}" in err
    finally:
        assert first.wait(timeout=120) == 0
    lines = (out / "frames.jsonl").read_text().splitlines()
    assert [json.loads(line)["frame"] for line in lines] == list(range(6))  # one line a frame
    assert not (out / ".retina.lock").exists()  # released when the first run ended


def test_a_lock_left_by_a_dead_run_is_taken_over(tmp_path):
    import socket
    import subprocess
    import sys

    from retina_gui.core.storage.lock import LOCK_NAME, directory_lock

    child = [sys.executable, "-c", "import os; print(os.getpid())"]
    dead_pid = int(subprocess.run(child, capture_output=True, text=True).stdout)  # it has ended
    (tmp_path / LOCK_NAME).write_text(
        json.dumps({"pid": dead_pid, "host": socket.gethostname(), "purpose": "a crashed run"})
    )
    with directory_lock(tmp_path, "a new run") as lock:
        record = json.loads(lock.read_text())
        assert record["pid"] != dead_pid and record["took_over_from"]["pid"] == dead_pid
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_campaign_warns_when_its_frames_will_not_fit_on_the_disk(
    bench, calibration, tmp_path, monkeypatch
):
    import retina_gui.core.hil.campaign.run as run

    monkeypatch.setattr(run, "free_mb", lambda _directory: 3.0)
    spec = campaign_spec_from_dict(star_spec(2, exposure_us=16000, stars={"n_stars": 40}))
    heard = []

    def progress(done, _total):
        heard.append(f"frame {done}")

    summary = run_campaign(
        bench,
        calibration,
        spec,
        tmp_path / "run",
        progress,
        health_ratio=None,
        on_warning=heard.append,
    )
    (warning,) = summary.warnings
    assert "has 3 MB free and the 2 frames left need about 4 MB" in warning
    assert heard == [warning, "frame 1", "frame 2"]  # said before the first frame
