"""The calibration wizard's gathered state and its session-directory helpers."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from PySide6.QtCore import SignalInstance

from hardware.base import Bench, CameraIntrinsics
from retina_gui.core.calibration.acquisition import Capture
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.pipeline import (
    CalibrationPlan,
    CalibrationRun,
    Matches,
    PatternSettings,
)
from retina_gui.core.compensation.validation import ValidationRun
from retina_gui.core.storage.paths import new_session_dir
from retina_gui.ui.common.workers import TaskRunner
from retina_gui.ui.workbench import Workbench


def default_session_dir() -> Path:
    return new_session_dir("calibration-sessions", "session")


class CalibrationState:
    """What the wizard has gathered so far (plain data, filled page by page)."""

    def __init__(self) -> None:
        self.intrinsics: CameraIntrinsics | None = None  # None: the bench camera's preset
        self.intrinsics_source = "camera preset"
        self.settings = PatternSettings()
        self.held_out_fraction = 0.2
        self.session_dir: Path | None = None
        self.plan: CalibrationPlan | None = None
        self.captures: list[Capture] = []
        self.acquired_this_run = 0
        self.loaded_from_session = 0
        self.matches: Matches | None = None
        self.run: CalibrationRun | None = None
        self.validations: dict[str, ValidationRun] = {}
        self.saved_path: Path | None = None
        self.validating: Calibration | None = None  # the current calibration, to validate only

    @property
    def folds(self) -> int:
        return max(2, round(1 / self.held_out_fraction))

    def calibration(self) -> Calibration | None:
        """The fitted calibration, with the validation statistics when there are some."""
        if self.run is None:
            return None
        calibration = self.run.calibration
        if not self.validations:
            return calibration
        statistics = dict(calibration.statistics)
        statistics["validation"] = {m: v.statistics for m, v in self.validations.items()}
        return dataclasses.replace(calibration, statistics=statistics)


def frame_path(session_dir: Path, job_name: str) -> Path:
    return session_dir / f"{job_name}.frame.npz"


def read_frame(session_dir: Path, job_name: str) -> np.ndarray | None:
    """The camera frame the acquisition saved for a job, when there is one."""
    path = frame_path(session_dir, job_name)
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        return data["data"]


class WizardHost(Protocol):
    """What a wizard page reaches of the calibration panel that holds it."""

    workbench: Workbench
    tasks: TaskRunner
    state: CalibrationState
    calibration_path: Path | None
    saved: SignalInstance  # the path of a calibration the wizard saved

    def bench(self) -> Bench: ...

    def page_id(self, name: str) -> int: ...

    def run_settings(self) -> dict[str, Any]: ...
