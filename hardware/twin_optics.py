"""The seam through which the simulated bench uses traced optics: protocols and their provider.

A profile whose [optics] names a design (`design = "retina-final"`) gets a twin whose screen ->
LoS map, spot and vignetting come from tracing that design's lens prescriptions with the bench's
mounting errors. The ray tracer and the lens catalogue belong to the core (retina_gui.core.design),
and `hardware` never imports the core: the core implements TwinOptics and the installed package
declares its factory as the entry point `retina.twin_optics` (pyproject.toml), which the simulated
bench loads (`open_twin_optics`) like a plugin. Without it (hardware installed on its own) a design
profile is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Protocol, runtime_checkable

import numpy as np

from hardware.base import LensSystemSpec, ProfileError
from hardware.presets import CameraPreset


@dataclass(frozen=True)
class Mounting:
    """A rigid mounting error: decentre (x, y) mm, tilt (about x, about y) rad, axial shift mm."""

    decentre_mm: tuple[float, float] = (0.0, 0.0)
    tilt_rad: tuple[float, float] = (0.0, 0.0)
    axial_mm: float = 0.0


@dataclass(frozen=True)
class TwinPose:
    """Where everything truly is: stage (group) positions along the rail from the screen (mm,
    positive towards the camera), the screen's own pose, each stage carrier's and each lens
    element's mounting error, and the camera pupil's decentre."""

    positions_mm: dict[str, float]  # "relay", "collimator", "camera" from the screen
    screen_rotation_rad: float = 0.0
    screen_decentre_mm: tuple[float, float] = (0.0, 0.0)
    screen_tilt_rad: tuple[float, float] = (0.0, 0.0)
    groups: dict[str, Mounting] = field(default_factory=dict)  # per stage role
    elements: tuple[Mounting, ...] = ()  # per lens element, in TwinOptics.elements order
    camera_decentre_mm: tuple[float, float] = (0.0, 0.0)


@runtime_checkable
class TracedMap(Protocol):
    """The optics of one pose, over screen-local coordinates (mm from the screen's centre along
    its own rows and columns): the camera's line of sight of each point (the chief ray's exit
    tangents, before the camera's own rotation), its inverse, the RMS spot radius on the
    detector of an ideal camera lens focused at infinity, and the share of the pupil reached."""

    def los(self, local_mm: np.ndarray) -> np.ndarray: ...

    def local_mm(self, los: np.ndarray) -> np.ndarray: ...

    def spot_rms_mm(self, local_mm: np.ndarray) -> np.ndarray: ...

    def transmission(self, local_mm: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class TwinOptics(Protocol):
    """A design for one camera: its lens elements (role, part) in light order, the equivalent
    lens systems a profile states, the stage positions (from the screen) that place it for a
    screen height filling the camera's short side, and the traced map of any pose over a
    screen of some half-size (mm)."""

    design: str
    elements: tuple[tuple[str, str], ...]
    relay: LensSystemSpec
    collimator: LensSystemSpec
    design_fov_deg: float

    def nominal_positions_mm(self, screen_height_mm: float) -> dict[str, float]: ...

    def check_screen(self, screen_height_mm: float, half_size_mm: tuple[float, float]) -> None:
        """ValueError when the chief rays of a screen this size miss the lenses placed for it."""

    def traced_map(self, pose: TwinPose, half_size_mm: tuple[float, float]) -> TracedMap: ...


ENTRY_POINTS = "retina.twin_optics"  # the installed implementation's entry-point group


def open_twin_optics(design: str, preset: CameraPreset) -> TwinOptics:
    """The traced optics of `design` for the camera `preset`, from the installed implementation
    (ProfileError when none is installed)."""
    found = entry_points(group=ENTRY_POINTS)
    if not found:
        raise ProfileError(
            f"[optics] design = {design!r} needs the workbench's ray tracer, which is not "
            f"installed (no {ENTRY_POINTS!r} entry point); install the workbench as the README "
            "says (pip install .)"
        )
    factory = next(iter(found)).load()
    return factory(design, preset)
