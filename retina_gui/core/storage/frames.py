"""Camera frames on disk: 16-bit TIFF with the acquisition metadata as JSON in the description.

The description holds {"format_version", "kind": "retina-frame", "timestamp", "exposure_us",
"gain_db", "frame_id", "bit_depth", ...extra}; reading checks kind and version.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import tifffile

from hardware.base import Frame
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import atomic_path
from retina_gui.core.storage.documents import OTHER_VERSION_ADVICE, check_document

FORMAT_VERSION = 1
KIND = "retina-frame"


def save_frame_tiff(path: str | Path, frame: Frame, **extra: Any) -> Path:
    """Write `frame` as an uncompressed 16-bit TIFF; `extra` goes into the metadata."""
    path = Path(path)
    metadata = {
        "format_version": FORMAT_VERSION,
        "kind": KIND,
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
            temporary, data.astype(np.uint16), description=json.dumps(metadata), metadata=None
        )
    return path


def load_frame_tiff(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """The pixels and the metadata of a frame written by `save_frame_tiff`."""
    try:
        with tifffile.TiffFile(path) as tiff:
            page = tiff.pages[0]
            data = page.asarray()
            description = page.description
    except (OSError, tifffile.TiffFileError) as error:
        raise RetinaError(f"{path} is not a readable TIFF ({error})") from None
    try:
        metadata = json.loads(description)
    except json.JSONDecodeError:
        raise RetinaError(
            f"{path} has no workbench frame metadata; it was not saved by RETINA"
        ) from None
    check_document(metadata, KIND, FORMAT_VERSION, path, "workbench frame", OTHER_VERSION_ADVICE)
    return data, metadata
