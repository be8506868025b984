"""Argument checks every driver shares, each raising the protocol's error with the fix."""

from __future__ import annotations

import numpy as np

from hardware.base import FrameFormatError, SettingError, SoftLimitError


def check_display_frame(
    frame: np.ndarray, name: str, width: int, height: int, bit_depth: int
) -> None:
    """A display frame must be exactly (height, width), uint8 for 8-bit panels, else uint16."""
    dtype = np.uint8 if bit_depth <= 8 else np.uint16
    if not isinstance(frame, np.ndarray):
        raise FrameFormatError(f"display '{name}': a frame must be a numpy array")
    if frame.shape != (height, width) or frame.dtype != dtype:
        raise FrameFormatError(
            f"display '{name}': got a {frame.dtype} frame of shape {frame.shape}; it shows "
            f"{np.dtype(dtype).name} frames of shape ({height}, {width}) (rows, columns), "
            "one value per screen pixel"
        )
    if bit_depth not in (8, 16) and int(frame.max(initial=0)) >= 1 << bit_depth:
        raise FrameFormatError(
            f"display '{name}': values exceed the panel's {bit_depth}-bit range; scale to "
            f"0..{(1 << bit_depth) - 1}"
        )


def check_setting(device: str, setting: str, value: float, limits: tuple[float, float]) -> float:
    """The value as a float when inside [low, high]; SettingError naming the range otherwise."""
    try:
        value = float(value)
    except (TypeError, ValueError) as error:
        raise SettingError(f"{device}: {setting} must be a number, got {value!r}") from error
    low, high = limits
    if not np.isfinite(value) or not low <= value <= high:
        raise SettingError(
            f"{device}: {setting} {value:g} is outside its range [{low:g}, {high:g}]; "
            "choose a value inside it"
        )
    return value


def check_count(device: str, setting: str, value: int, limits: tuple[int, int]) -> int:
    """A whole number inside [low, high] (samples to average, ...); SettingError otherwise."""
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise SettingError(
            f"{device}: {setting} must be a whole number in {low}..{high}, got {value!r}"
        )
    return value


def check_stage_target(name: str, target_mm: float, limits_mm: tuple[float, float]) -> float:
    """The target as a float when inside the soft limits; SoftLimitError (nothing moved) else."""
    try:
        target = float(target_mm)
    except (TypeError, ValueError) as error:
        raise SoftLimitError(
            f"stage '{name}': target must be a number of mm, got {target_mm!r}"
        ) from error
    low, high = limits_mm
    if not np.isfinite(target) or not low <= target <= high:
        raise SoftLimitError(
            f"stage '{name}': target {target:.4f} mm is outside its soft limits "
            f"[{low:g}, {high:g}] mm; nothing moved. Choose a target inside them, or change "
            "limits_mm in the bench profile if the mechanics allow it"
        )
    return target
