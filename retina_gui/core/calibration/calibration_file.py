"""The calibration file: JSON metadata, statistics and the error-model coefficients (section 5.2).

One human-readable JSON file with `format_version`; loading refuses other versions and malformed
content with a message that names the problem and the fix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.error_model import ErrorModel, error_model_from_dict
from retina_gui.core.calibration.intrinsics import check_intrinsics
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import check_document, document_header, read_header
from retina_gui.core.storage.schema import Fields, read_json

FORMAT_VERSION = 1
KIND = "retina-calibration"


@dataclass(frozen=True)
class Calibration:
    """A fitted facility: the screen camera, the camera intrinsics used, and D / D^-1."""

    screen: ScreenCamera
    camera: CameraIntrinsics
    model: ErrorModel
    metadata: dict = field(default_factory=dict)  # bench, seed, stages, temperature, time, ...
    statistics: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "kind": KIND,
            "metadata": self.metadata,
            "statistics": self.statistics,
            "screen": {
                "width": self.screen.width,
                "height": self.screen.height,
                "focal_px": self.screen.focal_px,
            },
            "camera": {
                "width": self.camera.width,
                "height": self.camera.height,
                "camera_matrix": np.asarray(self.camera.camera_matrix).tolist(),
                "dist_coeffs": np.asarray(self.camera.dist_coeffs).ravel().tolist(),
            },
            "model": self.model.to_dict(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the file whole or not at all (a crash leaves the previous one intact), with the
        version of the workbench that wrote it."""
        document = {**document_header(KIND, FORMAT_VERSION), **self.to_dict()}
        return write_text_atomic(path, json.dumps(document, indent=1))


MAX_SIDE_PX = 100_000
MAX_FOCAL_PX = 1e8  # a screen seen through a 10 m focal length from 1 um pixels
ADVICE = "recalibrate, or open it with the workbench that wrote it"


def _side(value: int) -> str | None:
    return None if 0 < value <= MAX_SIDE_PX else f"must be in 1..{MAX_SIDE_PX} px"


def _focal(value: float) -> str | None:
    return None if 1 <= abs(value) <= MAX_FOCAL_PX else f"|focal| must be in 1..{MAX_FOCAL_PX:g} px"


def calibration_from_dict(data: Any, path: Path | str = "<calibration>") -> Calibration:
    """Rebuild a Calibration from `to_dict` output, checking version and content: the error
    model must map the screen's lines of sight to finite ones and back."""
    path = Path(path)
    check_document(data, KIND, FORMAT_VERSION, path, "RETINA calibration file", ADVICE)
    root = Fields(path, "", data, "recalibrate")
    read_header(root)
    screen_fields = root.table("screen")
    screen = ScreenCamera(
        screen_fields.get("width", int, check=_side),
        screen_fields.get("height", int, check=_side),
        screen_fields.get("focal_px", float, check=_focal),
    )
    screen_fields.done()
    camera_fields = root.table("camera")
    camera = CameraIntrinsics(
        camera_matrix=camera_fields.array("camera_matrix", (3, 3)),
        dist_coeffs=camera_fields.array("dist_coeffs", (None,)),
        width=camera_fields.get("width", int, check=_side),
        height=camera_fields.get("height", int, check=_side),
    )
    camera_fields.done()
    check_intrinsics(camera, path, "camera.camera_matrix", "recalibrate")
    model_fields = root.table("model")
    model = error_model_from_dict(model_fields.data, path, "model")
    w, h = screen.width, screen.height
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])
    with np.errstate(all="ignore"):
        forward = model.forward(screen.los(corners))
        finite = np.all(np.isfinite(forward)) and np.all(np.isfinite(model.inverse(forward)))
    if not finite:
        raise RetinaError(f"{path}: 'model' maps the screen's corners to infinity; recalibrate")
    metadata = root.get("metadata", dict, {})
    statistics = root.get("statistics", dict, {})
    root.done()
    return Calibration(screen, camera, model, metadata, statistics)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file; RetinaError naming the file on any problem."""
    path = Path(path)
    if not path.exists():
        raise RetinaError(f"calibration file {path} does not exist; run `retina calibrate`")
    return calibration_from_dict(read_json(path, "calibration file"), path)
