"""Every file the workbench writes is whole or absent: a write cut short leaves the old file."""

import json
import os

import numpy as np
import pytest

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.calibration_file import Calibration, load_calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.directory import LOG, read_log
from retina_gui.core.preliminary.feasibility import read_npz, write_npz
from retina_gui.core.storage import atomic
from retina_gui.core.storage.atomic import atomic_path, write_text_atomic
from retina_gui.core.storage.lock import directory_lock


def leftovers(directory) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".part" in p.name)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = write_text_atomic(tmp_path / "a.json", "old")
    with pytest.raises(RuntimeError), atomic_path(path) as temporary:
        temporary.write_text("half of the ne")
        raise RuntimeError("power cut")
    assert path.read_text() == "old" and leftovers(tmp_path) == []
    write_text_atomic(path, "new")
    assert path.read_text() == "new" and leftovers(tmp_path) == []


def test_a_new_file_has_the_usual_mode_and_a_rewritten_one_keeps_its_own(tmp_path):
    path = write_text_atomic(tmp_path / "frame.json", "{}")
    assert path.stat().st_mode & 0o777 == atomic.FILE_MODE and atomic.FILE_MODE & 0o044
    path.chmod(0o640)
    write_text_atomic(path, "[]")
    assert path.stat().st_mode & 0o777 == 0o640


def test_a_directory_or_device_is_never_written_over(tmp_path):
    (tmp_path / "out.json").mkdir()
    for target in (tmp_path / "out.json", "/dev/null"):
        with pytest.raises(RetinaError, match="is not a regular file"):
            write_text_atomic(target, "{}")
    assert (tmp_path / "out.json").is_dir() and os.path.exists("/dev/null")
    assert not os.path.isfile("/dev/null")


def test_the_temporary_keeps_the_extension_writers_choose_formats_by(tmp_path):
    with atomic_path(tmp_path / "frame.png") as temporary:
        assert temporary.suffix == ".png" and temporary.parent == tmp_path
        temporary.write_bytes(b"x")


def test_the_next_writer_removes_the_temporaries_of_a_killed_write(tmp_path):
    frame = write_text_atomic(tmp_path / "frame-0001.tif", "whole")
    (tmp_path / ".frame-0002.x1y2z3.part.tif").write_text("half of a fra")  # killed mid-write
    (tmp_path / "notes.part.txt").write_text("the user's")  # not a temporary: kept
    with directory_lock(tmp_path, "a test campaign"):
        assert leftovers(tmp_path) == ["notes.part.txt"]
    assert frame.read_text() == "whole"


def small_calibration(note: int) -> Calibration:
    grid = np.stack(np.meshgrid(np.linspace(-0.1, 0.1, 12), np.linspace(-0.08, 0.08, 10)), -1)
    los = grid.reshape(-1, 2)
    model, _ = fit_error_model(los, 1.01 * los + 0.002 * los**2, degree=2)
    camera = CameraIntrinsics(
        np.array([[7000.0, 0, 1023.5], [0, 7000, 767.5], [0, 0, 1]]), np.zeros(5), 2048, 1536
    )
    return Calibration(ScreenCamera(320, 200, -400.0), camera, model, {"n": note})


def test_a_calibration_save_cut_short_keeps_the_previous_calibration(tmp_path, monkeypatch):
    path = small_calibration(1).save(tmp_path / "calib.json")

    def cut_short(_fd):
        raise OSError(5, "Input/output error")  # the write never reached the disk

    monkeypatch.setattr(atomic.os, "fsync", cut_short)
    with pytest.raises(OSError, match="Input/output error"):
        small_calibration(2).save(path)
    monkeypatch.undo()
    assert load_calibration(path).metadata == {"n": 1} and leftovers(tmp_path) == []


def test_the_campaign_log_rewrite_is_whole_or_not_done(tmp_path, monkeypatch):
    for name in ("frame.tif", "display.tif"):
        (tmp_path / name).write_bytes(b"pixels")
    files = {"camera_frame": "frame.tif", "display_frame": "display.tif", "exposure_us": 1e4}
    files |= {"errors_arcsec": [1.5], "errors_px": [0.05]}
    lines = [json.dumps({"frame": k, **files}) for k in range(60)]
    log = tmp_path / LOG
    log.write_text("\n".join(lines) + '\n{"frame": 60, "stat')  # a crash cut the last line
    before = log.read_text()

    def cut(*_args):
        raise OSError(5, "I/O error")

    monkeypatch.setattr(atomic.os, "replace", cut)
    with pytest.raises(OSError):
        read_log(tmp_path)
    assert log.read_text() == before  # not 7 lines of 60: untouched
    monkeypatch.undo()
    assert sorted(read_log(tmp_path)[0]) == list(range(60))
    assert len(log.read_text().splitlines()) == 60 and leftovers(tmp_path) == []


def test_an_npz_is_written_at_exactly_the_path_given(tmp_path):
    path = tmp_path / "map"  # numpy alone would write map.npz
    write_npz(path, "test", values=np.arange(3))
    assert path.exists() and not (tmp_path / "map.npz").exists()
    assert read_npz(path, "test", ["values"])["values"].tolist() == [0, 1, 2]
    assert os.listdir(tmp_path) == ["map"]


def test_a_full_disk_names_the_file_the_free_space_and_the_fix(tmp_path, monkeypatch):
    import errno

    from retina_gui.core.errors import RetinaError

    path = write_text_atomic(tmp_path / "calib.json", "old")

    def no_space(self, *_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(type(path), "write_text", no_space)
    with pytest.raises(RetinaError) as error:
        write_text_atomic(path, "new")
    monkeypatch.undo()
    message = str(error.value)
    assert f"{path} could not be written" in message and "MB free" in message
    assert "free some space or write to another disk" in message
    assert path.read_text() == "old" and leftovers(tmp_path) == []
