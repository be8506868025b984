"""Mutation fuzz of camera frame TIFFs: every mutant is refused naming the file, or is a 2-D
integer frame within its bit depth with finite acquisition metadata."""

import io
import json
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import tifffile
from fuzzing import array_mutants, assert_held, byte_mutants, fuzz_settings, tree_mutants
from hypothesis import given
from hypothesis import strategies as st

from hardware.base import Frame
from retina_gui.core.imaging.centroids import detect_spots
from retina_gui.core.storage.frames import load_frame_tiff, save_frame_tiff

EXAMPLES = 300
NAME = "frame.tiff"
PIXELS = ((np.arange(48 * 64, dtype=np.uint16).reshape(48, 64) * 37) % 4096).astype(np.uint16)
FRAME = Frame(PIXELS, timestamp=12.5, exposure_us=3000.0, gain_db=6.0, frame_id=42, bit_depth=12)


def valid_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as directory:
        return save_frame_tiff(Path(directory) / NAME, FRAME, camera="cam-25mm").read_bytes()


VALID_BYTES = valid_bytes()
with tifffile.TiffFile(io.BytesIO(VALID_BYTES)) as valid:
    METADATA = json.loads(valid.pages[0].description)


def tiff_bytes(pixels: np.ndarray, metadata: object) -> bytes:
    """A TIFF of `pixels` (text and objects, which TIFF cannot hold, as int32) and `metadata`."""
    if pixels.dtype.kind not in "biufc":
        pixels = PIXELS.astype(np.int32)
    stream = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tifffile warns of the empty and odd arrays it writes
        tifffile.imwrite(stream, pixels, description=json.dumps(metadata), metadata=None)
    return stream.getvalue()


MUTANTS = st.one_of(
    byte_mutants(VALID_BYTES),
    tree_mutants(METADATA, lambda metadata: tiff_bytes(PIXELS, metadata)),
    array_mutants(
        {"pixels": PIXELS},
        lambda arrays: tiff_bytes(arrays.get("pixels", PIXELS[:0]), METADATA),
    ),
)
read = load_frame_tiff


def use(frame) -> None:
    pixels, metadata = frame
    assert pixels.ndim == 2 and pixels.size and pixels.dtype == np.uint16, pixels.dtype
    assert 8 <= metadata["bit_depth"] <= 16 and pixels.max() < 2 ** metadata["bit_depth"]
    assert math.isfinite(metadata["timestamp"]) and metadata["timestamp"] >= 0
    assert math.isfinite(metadata["exposure_us"]) and metadata["exposure_us"] > 0
    assert math.isfinite(metadata["gain_db"]) and metadata["frame_id"] >= 0
    detect_spots(pixels.astype(float))


def test_a_saved_frame_reads_back_identically(tmp_path):
    path = tmp_path / NAME
    path.write_bytes(VALID_BYTES)
    pixels, metadata = read(path)
    assert np.array_equal(pixels, PIXELS) and metadata == METADATA
    use((pixels, metadata))


@fuzz_settings(EXAMPLES)
@given(MUTANTS)
def test_fuzz_frame_tiff(data):
    assert_held(NAME, data, read, use)
