"""Camera frames on disk: 16-bit TIFF with the acquisition metadata as JSON in the description.

The description holds {"format_version", "kind": "retina-frame", "timestamp", "exposure_us",
"gain_db", "frame_id", "bit_depth", ...extra}; reading checks kind and version.
"""

from __future__ import annotations

import io
import json
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import tifffile

from hardware.base import Frame
from hardware.config import non_negative, positive, read_bytes
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import atomic_path
from retina_gui.core.storage.documents import (
    OTHER_VERSION_ADVICE,
    check_document,
    document_header,
    read_header,
)
from retina_gui.core.storage.schema import Fields, parse_json

FORMAT_VERSION = 1
KIND = "retina-frame"
FRAME_DEFLATE_LEVEL = 1  # a campaign frame in ~50 ms at ~1.5 MB (6.3 MB raw); 6 is 20x slower
MAX_FRAME_BYTES = 2**28  # a 16-bit frame of 8192 x 8192 pixels is 128 MB


def save_frame_tiff(path: str | Path, frame: Frame, **extra: Any) -> Path:
    """Write `frame` as a 16-bit TIFF, lossless (deflate with horizontal differencing, which any
    TIFF reader opens); `extra` goes into the metadata."""
    path = Path(path)
    metadata = {
        **document_header(KIND, FORMAT_VERSION),
        "timestamp": frame.timestamp,
        "exposure_us": frame.exposure_us,
        "gain_db": frame.gain_db,
        "frame_id": frame.frame_id,
        "bit_depth": frame.bit_depth,
        **extra,
    }
    data = np.asarray(frame.data)
    if data.ndim != 2 or data.dtype.kind not in "ui" or data.dtype.itemsize > 2:
        raise RetinaError(
            f"a frame to save must be a 2-D 8- or 16-bit integer image, got {data.dtype} "
            f"{data.shape}"
        )
    with atomic_path(path) as temporary:
        tifffile.imwrite(
            temporary,
            data.astype(np.uint16),
            description=json.dumps(metadata),
            metadata=None,
            compression="zlib",
            compressionargs={"level": FRAME_DEFLATE_LEVEL},
            predictor=2,
        )
    return path


def load_frame_tiff(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """The pixels and the metadata of a frame written by `save_frame_tiff`: its metadata checked
    before any pixel is decoded, the pixels a 2-D uint16 image within the frame's bit depth."""
    path = Path(path)
    data = read_bytes(path, "frame TIFF", RetinaError, MAX_FRAME_BYTES)
    try:
        with tifffile.TiffFile(io.BytesIO(data)) as tiff:
            page = tiff.pages[0]
            metadata = _metadata(path, page.description)
            if len(page.shape) != 2 or page.dtype != np.uint16:
                raise RetinaError(
                    f"{path}: the frame is {page.dtype} {page.shape}; a workbench frame is a "
                    "2-D uint16 image: save it again with the workbench"
                )
            if math.prod(page.shape) * 2 > MAX_FRAME_BYTES:
                raise RetinaError(
                    f"{path}: a frame of {page.shape} pixels is larger than any camera's"
                )
            pixels = page.asarray()
    except RetinaError:
        raise
    except (tifffile.TiffFileError, ValueError, KeyError, IndexError, EOFError) as error:
        raise RetinaError(f"{path} is not a readable TIFF or is cut short ({error})") from None
    except (zlib.error, RuntimeError) as error:  # the codec's (imagecodecs' errors are these)
        raise RetinaError(
            f"{path}: its pixels do not decode; the file is corrupt ({error})"
        ) from None
    except NotImplementedError as error:  # a compression or layout the workbench never writes
        raise RetinaError(f"{path}: not a workbench frame TIFF ({error})") from None
    top = 2 ** metadata["bit_depth"] - 1
    if pixels.size == 0 or pixels.max() > top:
        found = "no pixel" if pixels.size == 0 else f"pixel values up to {pixels.max()}"
        raise RetinaError(
            f"{path}: holds {found}; a {metadata['bit_depth']}-bit frame holds 0..{top}"
        )
    return pixels, metadata


def _metadata(path: Path, description: str) -> dict[str, Any]:
    """The frame's acquisition metadata (the TIFF description), checked."""
    metadata = parse_json(description or "", f"{path}: its description", "workbench frame")
    check_document(metadata, KIND, FORMAT_VERSION, path, "workbench frame", OTHER_VERSION_ADVICE)
    fields = Fields(path, "metadata", metadata, "the frame's metadata is corrupt")
    read_header(fields)
    fields.get("timestamp", float, check=non_negative)
    fields.get("exposure_us", float, check=positive)
    fields.get("gain_db", float)
    fields.get("frame_id", int, check=non_negative)
    fields.get("bit_depth", int, check=lambda bits: None if 8 <= bits <= 16 else "must be 8..16")
    for key in fields.names():  # the caller's extra metadata
        fields.get(key, (str, int, float, bool, list, dict, type(None)))
    return metadata
