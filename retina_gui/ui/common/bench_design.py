"""The lens configuration a connected bench declares: its nominal optics, its camera preset and
its screen height (the lens panel starts from it, the alignment panel places stages by it)."""

from __future__ import annotations

from functools import lru_cache

from hardware.base import Bench
from hardware.presets import load_camera_preset
from retina_gui.core.design.configuration import (
    CameraSpec,
    DesignReport,
    FacilityConfig,
    config_from_optics,
    evaluate,
    with_focus_shift,
)
from retina_gui.core.design.twin_optics import open_design_twin


def camera_from_preset(name: str) -> CameraSpec:
    """The camera of a bundled preset, as the lens configuration describes cameras."""
    preset = load_camera_preset(name)
    return CameraSpec(
        name=preset.name,
        focal_mm=preset.focal_length_mm,
        sensor_height_mm=preset.sensor_height_mm,
        pixel_pitch_mm=preset.pixel_pitch_mm,
        f_number=preset.f_number,
        sensor_width_mm=preset.sensor_width_mm,
    )


def bench_config(bench: Bench) -> FacilityConfig:
    """The configuration a bench profile declares, with its camera preset and screen height."""
    display = bench.display
    camera = camera_from_preset(bench.optics.camera_preset)
    return config_from_optics(
        bench.optics,
        camera,
        display.height * display.pixel_pitch_mm,
        display.width * display.pixel_pitch_mm,
    )


@lru_cache(maxsize=8)
def _focus_shift_mm(design: str, preset: str, screen_height_mm: float) -> float:
    twin = open_design_twin(design, load_camera_preset(preset))
    return twin.focused(screen_height_mm).screen_shift_mm


def bench_design(bench: Bench) -> tuple[FacilityConfig, DesignReport]:
    """The bench's declared configuration and its report; a design's with the screen focused
    as the ray tracer focuses it (the stage targets the twin of that design starts at)."""
    config = bench_config(bench)
    report = evaluate(config)
    optics = bench.optics
    if optics.design is not None:
        shift = _focus_shift_mm(optics.design, optics.camera_preset, config.filled_height_mm)
        report = with_focus_shift(report, shift)
    return config, report
