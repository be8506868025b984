"""The calibration file: JSON metadata, statistics and the error-model coefficients (section 5.2).

One human-readable JSON file with `format_version`; loading refuses other versions and malformed
content with a message that names the problem and the fix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware.base import CameraIntrinsics
from retina_gui.core.calibration.error_model import ErrorModel, error_model_from_dict
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import check_document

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
        """Write the file whole or not at all (a crash leaves the previous one intact)."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1))


def _section(data: dict, key: str, path: Path) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise RetinaError(f"{path}: missing or malformed '{key}' section; recalibrate")
    return value


def calibration_from_dict(data: dict, path: Path | str = "<calibration>") -> Calibration:
    """Rebuild a Calibration from `to_dict` output, checking version and content."""
    path = Path(path)
    check_document(
        data,
        KIND,
        FORMAT_VERSION,
        path,
        "RETINA calibration file",
        "recalibrate, or open it with the workbench that wrote it",
    )
    screen, camera = _section(data, "screen", path), _section(data, "camera", path)
    try:
        screen_camera = ScreenCamera(
            int(screen["width"]), int(screen["height"]), float(screen["focal_px"])
        )
        intrinsics = CameraIntrinsics(
            camera_matrix=np.asarray(camera["camera_matrix"], dtype=float),
            dist_coeffs=np.asarray(camera["dist_coeffs"], dtype=float),
            width=int(camera["width"]),
            height=int(camera["height"]),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise RetinaError(f"{path}: malformed screen or camera section ({error!r})") from None
    if intrinsics.camera_matrix.shape != (3, 3) or intrinsics.dist_coeffs.ndim != 1:
        raise RetinaError(f"{path}: camera_matrix must be 3x3 and dist_coeffs a flat list")
    if screen_camera.width <= 0 or screen_camera.height <= 0 or screen_camera.focal_px == 0:
        raise RetinaError(f"{path}: the screen section needs a positive size and non-zero focal")
    try:
        model = error_model_from_dict(_section(data, "model", path))
    except RetinaError as error:
        raise RetinaError(f"{path}: {error}") from None
    metadata = data.get("metadata", {})
    statistics = data.get("statistics", {})
    if not isinstance(metadata, dict) or not isinstance(statistics, dict):
        raise RetinaError(f"{path}: 'metadata' and 'statistics' must be JSON objects")
    return Calibration(screen_camera, intrinsics, model, metadata, statistics)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file; RetinaError naming the file on any problem."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RetinaError(
            f"calibration file {path} does not exist; run `retina calibrate`"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise RetinaError(f"{path} is not valid JSON ({error}); recalibrate") from None
    return calibration_from_dict(data, path)
