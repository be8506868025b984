"""The HIL campaign panel on the simulated bench: runs, resumes, refusals, the Moon and the sky."""

import json
from collections import Counter
from pathlib import Path

import pytest

from hardware.base import DeviceLostError
from retina_gui.core.hil.campaign import CampaignSummary, read_log
from retina_gui.core.hil.sky.attitudes import random_attitudes, write_attitude_file
from retina_gui.ui.campaign.panel import (
    CAMPAIGN_DIR,
    COLUMNS,
    OPEN_ITEM,
    CampaignPanel,
    format_summary,
)


@pytest.fixture
def calibration(seed1_calibration):
    return seed1_calibration


@pytest.fixture
def panel(shown_panel, calibration):
    panel = shown_panel(CampaignPanel)
    panel.workbench.set_calibration("seed-1 calibration", calibration=calibration)
    return panel


def run(panel, qtbot, out_dir, frames):
    panel.out_dir.setText(str(out_dir))
    panel.frames.setValue(frames)
    panel.start_button.click()
    qtbot.waitUntil(lambda: not panel.tasks.is_busy(), timeout=60000)
    return panel.summary


def log_lines(out_dir) -> list[dict]:
    return [json.loads(line) for line in (out_dir / "frames.jsonl").read_text().splitlines()]


def test_no_calibration_disables_start_with_the_reason(shown_panel):
    panel = shown_panel(CampaignPanel)
    assert not panel.start_button.isEnabled()
    assert "No calibration is loaded" in panel.calibration_label.text()
    names = [panel.spec_combo.itemText(i) for i in range(panel.spec_combo.count())]
    assert names == ["moon", "sky", "stars-subpixel", OPEN_ITEM]
    assert panel.spec_combo.currentText() == "stars-subpixel" and panel.frames.value() == 20
    assert panel.out_dir.text().endswith("campaigns/stars-subpixel")


def test_star_campaign_fills_the_table_from_the_log(panel, qtbot, tmp_path, heartbeat):
    out = tmp_path / "stars"
    assert panel.start_button.isEnabled()
    heartbeat.start()
    summary = run(panel, qtbot, out, 2)
    heartbeat.assert_no_stall()
    assert summary is not None and summary.frames == 2
    lines = log_lines(out)
    assert panel.table.rowCount() == len(lines) == 2
    for row, entry in enumerate(lines):
        stats = entry["statistics"]
        cells = [panel.table.item(row, column).text() for column in range(4)]
        lost = stats["stars_off_screen"]  # the exact fill's screen misses the sensor's edge rows
        assert cells == [
            str(entry["frame"]),
            f"{stats['matched']} / {stats['stars']}" + (f" ({lost} off screen)" if lost else ""),
            f"{stats['error_arcsec']['p50']:.2f}",
            f"{stats['error_arcsec']['p99']:.2f}",
        ]
    assert f"p99 {summary.errors_arcsec['p99']:.2f}″" in panel.status.text()
    assert panel.frame_image.image is not None and panel.frame_image.image.max() > 0
    assert len(panel.p99_curve.xData) == 2
    assert panel.resume_label.text().startswith("complete: all 2 frames")

    panel.frames.setValue(1)  # fewer frames: refused, and Start says so by being disabled
    assert "Start will refuse it" in panel.resume_label.text()
    assert "of 2 frames" in panel.resume_label.text() and not panel.start_button.isEnabled()
    panel.frames.setValue(3)  # more frames extend the campaign: only frame 2 is acquired
    assert panel.resume_label.text() == "extends the campaign of 2 frames: 2 of 3 done"
    assert panel.start_button.isEnabled()
    summary = run(panel, qtbot, out, 3)
    assert summary.frames == 3 and [line["frame"] for line in log_lines(out)] == [0, 1, 2]
    assert panel.table.rowCount() == 3

    (out / "frame-0001.tif").unlink()  # a logged frame's file lost: Start acquires it again
    summary = run(panel, qtbot, out, 3)
    assert summary.frames == 3 and panel.table.rowCount() == 3
    assert "warning: frame 1 is acquired again: frame-0001.tif is missing" in panel.status.text()
    (out / "campaign.json").unlink()  # frames nothing says the making of: refused
    panel.frames.setValue(4)
    assert "holds 3 logged frames but no campaign.json" in panel.resume_label.text()
    assert not panel.start_button.isEnabled()


def test_cancel_then_start_resumes_only_the_missing_frames(panel, qtbot, tmp_path):
    out = tmp_path / "resume"
    panel.tasks.progress.connect(lambda *_: panel.tasks.cancel_all())  # at the first report
    run(panel, qtbot, out, 3)
    done = len(read_log(out)[0])
    assert 1 <= done < 3 and panel.summary is None
    assert f"{done} of 3 frames kept" in panel.status.text()
    assert "Start" in panel.status.text() and "resume" in panel.status.text()
    assert panel.resume_label.text() == f"resumes {done} of 3 frames"
    first = (out / "frame-0000.tif").stat().st_mtime_ns

    panel.tasks.progress.disconnect()
    summary = run(panel, qtbot, out, 3)
    assert summary is not None and summary.frames == 3
    assert sorted(entry["frame"] for entry in log_lines(out)) == [0, 1, 2]  # each grabbed once
    assert (out / "frame-0000.tif").stat().st_mtime_ns == first
    assert panel.table.rowCount() == 3


def test_moon_campaign_runs_one_frame(panel, qtbot, tmp_path):
    panel.select_spec(CAMPAIGN_DIR / "moon.toml")
    assert panel.spec.kind == "moon" and panel.frames.value() == 10
    summary = run(panel, qtbot, tmp_path / "moon", 1)
    assert summary is not None and summary.kind == "moon" and summary.frames == 1
    assert panel.table.rowCount() == 1 and "limb pts" in panel.table.item(0, 1).text()
    assert "limb |offset|" in panel.status.text()


def test_a_lost_camera_is_said_in_the_banner_and_keeps_the_frames(
    panel, qtbot, tmp_path, monkeypatch
):
    bench, out = panel.workbench.bench, tmp_path / "lost"
    grab = bench.camera.grab

    def lost_after_the_first_frame(*args, **kwargs):
        if (out / "frames.jsonl").is_file() and (out / "frames.jsonl").read_text():
            raise DeviceLostError("simulated camera unplugged")
        return grab(*args, **kwargs)

    monkeypatch.setattr(bench.camera, "grab", lost_after_the_first_frame)
    assert run(panel, qtbot, out, 2) is None
    assert "simulated camera unplugged" in panel.banner.text
    assert "1 of 2 frames kept" in panel.banner.text and "run it again" in panel.banner.text
    assert len(log_lines(out)) == 1 and panel.table.rowCount() == 1


def test_a_summary_line_carries_the_campaign_warnings():
    summary = CampaignSummary(
        "stars", 2, Path("run"), 16000.0, [], None, None, 0, [], ["the calibration was taken on"]
    )
    assert format_summary(summary).endswith("; warning: the calibration was taken on")


def headers(panel) -> tuple[str, ...]:
    count = panel.table.columnCount()
    return tuple(panel.table.horizontalHeaderItem(column).text() for column in range(count))


def test_sky_campaign_shows_the_attitude_solutions_and_the_stars_not_shown(panel, qtbot, tmp_path):
    panel.select_spec(CAMPAIGN_DIR / "sky.toml")
    assert headers(panel) == COLUMNS["sky"] and panel.attitude_plots.isVisibleTo(panel)
    assert not panel.p99_plot.isVisibleTo(panel)
    details = {
        panel.details.itemAt(row, panel.details.ItemRole.LabelRole).widget().text(): row
        for row in range(panel.details.rowCount())
    }
    assert {"catalogue", "magnitude limit", "epoch", "zero point", "attitudes"} <= set(details)
    assert panel.sky_editors.from_camera.isChecked()
    assert float(panel.sky_editors.zero_point.text()) > 0  # the camera's, to start a number from
    out = tmp_path / "sky"
    summary = run(panel, qtbot, out, 3)
    assert summary is not None and summary.kind == "sky" and summary.frames == 3
    lines = log_lines(out)
    assert panel.table.rowCount() == len(lines) == 3
    for row, entry in enumerate(lines):
        solution, stats = entry["solution"], entry["statistics"]
        cells = [panel.table.item(row, column).text() for column in range(5)]
        assert cells == [
            str(entry["frame"]),
            "yes" if solution["solved"] else "no",
            f"{solution['cross_boresight_arcsec']:.2f}",
            f"{solution['about_boresight_arcsec']:.2f}",
            f"{stats['stars_shown']} / {stats['stars_in_field']}",
        ]
    solved = [entry for entry in lines if entry["solution"]["solved"]]
    cross = [entry["solution"]["cross_boresight_arcsec"] for entry in solved]
    assert list(panel.attitude_plots.cross.yData) == cross and len(cross) >= 2
    assert len(panel.attitude_plots.roll.xData) == len(solved)
    assert panel.attitude_plots.distribution.curves  # the CDFs of both errors
    attitude = summary.attitude
    assert f"attitude solved on {attitude['solved_pct']:.0f}% of 3 frames" in panel.status.text()
    assert f"roll p99 {attitude['about_boresight_arcsec']['p99']:.2f}″" in panel.status.text()

    latest = lines[-1]["stars"]
    states = Counter(star["state"] for star in latest)
    text = panel.stars_label.text()
    assert text.startswith("frame 2 (latest): not shown: ")
    for state, count in states.items():
        assert (f"{count} {state}" in text) == (state != "shown")
    panel.table.selectRow(0)
    first = Counter(star["state"] for star in lines[0]["stars"])
    assert panel.stars_label.text().startswith("frame 0 (selected)")
    assert panel.table.item(0, 1).toolTip() == panel.stars_label.text().split(": ", 1)[1]
    for state in first.keys() - {"shown"}:
        assert f"{first[state]} {state}" in panel.stars_label.text()

    panel.select_spec(CAMPAIGN_DIR / "stars-subpixel.toml")  # back to stars: their columns
    assert headers(panel) == COLUMNS["stars"] and panel.table.rowCount() == 0
    assert panel.p99_plot.isVisibleTo(panel) and not panel.attitude_plots.isVisibleTo(panel)
    assert not panel.stars_label.isVisibleTo(panel) and panel.sky_editors is None


def test_sky_settings_edited_are_checked_and_run(panel, qtbot, tmp_path):
    panel.select_spec(CAMPAIGN_DIR / "sky.toml")
    editors, out = panel.sky_editors, tmp_path / "edited"
    panel.out_dir.setText(str(out))
    panel.frames.setValue(2)
    editors.from_camera.setChecked(False)
    editors.zero_point.setText("lots")
    assert "sky.zero_point_e_per_s: must be a number" in panel.resume_label.text()
    assert str(CAMPAIGN_DIR) not in panel.resume_label.text()
    assert not panel.start_button.isEnabled()
    editors.zero_point.setText("2e7")
    editors.source.setCurrentText("file")
    assert not editors.file_row.isHidden() and editors.slew.isHidden()
    assert "attitudes.file: missing" in panel.resume_label.text()
    attitudes = write_attitude_file(tmp_path / "attitudes.csv", random_attitudes(5, [0, 1]))
    editors.file.setText(str(attitudes))
    editors.magnitude_limit.setValue(5.5)
    assert (
        panel.resume_label.text() == "new campaign of 2 frames" and panel.start_button.isEnabled()
    )
    spec = panel.run_spec()
    assert spec.sky.magnitude_limit == 5.5 and spec.sky.zero_point_e_per_s == 2e7
    assert spec.attitudes.source == "file" and spec.attitudes.file == str(attitudes.resolve())
    state = panel.session_state()["sky"]
    assert state["attitude_source"] == "file" and state["magnitude_limit"] == 5.5

    summary = run(panel, qtbot, out, 2)
    assert summary is not None and summary.frames == 2
    manifest = json.loads((out / "campaign.json").read_text())["spec"]
    assert manifest["sky"]["zero_point_e_per_s"] == 2e7
    assert manifest["attitudes"]["source"] == "file"
    assert max(s["magnitude"] for e in log_lines(out) for s in e["stars"]) <= 5.5
    editors.magnitude_limit.setValue(6.0)  # another campaign than the one in the directory
    assert "Start will refuse it" in panel.resume_label.text()

    panel.select_spec(CAMPAIGN_DIR / "stars-subpixel.toml")
    panel.select_spec(CAMPAIGN_DIR / "sky.toml")  # a spec chosen again: its own values
    assert panel.sky_editors.magnitude_limit.value() == 6.5
    panel.restore_session({"spec": str(CAMPAIGN_DIR / "sky.toml"), "sky": state})
    assert panel.sky_editors.source.currentText() == "file"
    assert panel.sky_editors.magnitude_limit.value() == 5.5
