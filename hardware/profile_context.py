"""What the driver parsers share while a bench profile is read, and the settings every display
driver reads (hardware.profile reads the file, hardware.sim.builder builds the simulated devices;
both import this module, neither imports the other's internals)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hardware.base import FacilityOptics, OperatorPrompt
from hardware.config import Section, positive
from hardware.presets import CameraPreset


@dataclass
class ProfileContext:
    """What the driver parsers share while a profile is read."""

    path: Path
    root: Section
    optics: FacilityOptics
    preset: CameraPreset
    seed: int | None
    operator: OperatorPrompt | None
    sim: Any = None  # hardware.sim.builder.SimBuilder once a device is simulated
    nominal: bool = False  # a simulated bench without hidden errors (its truth is the design)
    twin_optics: Any = None  # hardware.twin_optics.TwinOptics of [optics] design, if named
    drivers: dict[str, str] = field(default_factory=dict)


def _bits(value: int) -> str | None:
    return None if 8 <= value <= 16 else "must be 8..16"


def display_settings(section: Section, default_name: str) -> dict[str, Any]:
    """The keys every display driver reads."""
    return {
        "name": section.get("name", str, default_name),
        "width": section.get("width", int, 1920, check=positive),
        "height": section.get("height", int, 1200, check=positive),
        "pixel_pitch_mm": section.get("pixel_pitch_mm", float, 0.0096, check=positive),
        "bit_depth": section.get("bit_depth", int, 8, check=_bits),
        "nominal_gamma": section.get("nominal_gamma", float, 2.2, check=positive),
    }
