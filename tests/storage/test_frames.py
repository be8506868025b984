"""Frames on disk (16-bit TIFF + JSON metadata) and the session log (JSON Lines)."""

import json

import numpy as np
import pytest
import tifffile

from hardware.base import Frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.frames import load_frame_tiff, save_frame_tiff
from retina_gui.core.storage.session_log import SessionLog, read_session_log


def test_frame_round_trip_keeps_pixels_and_metadata(tmp_path):
    data = (np.arange(48, dtype=np.uint16).reshape(6, 8) * 85) % 4096
    frame = Frame(data, timestamp=12.5, exposure_us=3000.0, gain_db=6.0, frame_id=42, bit_depth=12)
    path = save_frame_tiff(tmp_path / "f.tiff", frame, camera="cam-25mm")
    pixels, metadata = load_frame_tiff(path)
    assert pixels.dtype == np.uint16
    np.testing.assert_array_equal(pixels, data)
    assert metadata["exposure_us"] == 3000.0 and metadata["frame_id"] == 42
    assert metadata["camera"] == "cam-25mm" and metadata["format_version"] == 1


def test_foreign_or_future_tiffs_are_refused(tmp_path):
    tifffile.imwrite(tmp_path / "other.tiff", np.zeros((4, 4), np.uint16))
    with pytest.raises(RetinaError, match="not saved by RETINA|not a workbench frame"):
        load_frame_tiff(tmp_path / "other.tiff")
    meta = {"format_version": 7, "kind": "retina-frame"}
    tifffile.imwrite(
        tmp_path / "future.tiff",
        np.zeros((4, 4), np.uint16),
        description=json.dumps(meta),
        metadata=None,
    )
    with pytest.raises(RetinaError, match="format_version 7"):
        load_frame_tiff(tmp_path / "future.tiff")


def test_session_log_is_on_disk_as_it_happens(tmp_path):
    log = SessionLog.create(tmp_path, bench="sim", seed=1)
    log.record("stage_set", stage="relay", target_mm=234.6, position_mm=np.float64(234.5))
    # readable before the log is closed: every line is flushed
    header, events = read_session_log(log.path)
    assert header["bench"] == "sim" and header["format_version"] == 1
    assert events[0]["event"] == "stage_set" and events[0]["position_mm"] == 234.5
    log.close()
    (tmp_path / "bad.jsonl").write_text('{"kind": "retina-session-log", "format_version": 2}\n')
    with pytest.raises(RetinaError, match="format_version 2"):
        read_session_log(tmp_path / "bad.jsonl")
