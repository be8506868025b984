"""Bench self-test: open and exercise every device of a profile; per device, ok or the error."""

from __future__ import annotations

import contextlib
import threading
from typing import Any

import numpy as np

from hardware.base import HardwareError, OperatorPrompt
from hardware.profile import parse_profile

STAGE_STEP_MM = 0.5


def _display(display: Any) -> dict:
    dtype = np.uint8 if display.bit_depth <= 8 else np.uint16
    rows, cols = np.indices((display.height, display.width))
    pattern = (((rows + cols) // 64) % 2 * 100).astype(dtype)
    display.show(pattern)
    if not np.array_equal(display.current_frame(), pattern):
        raise HardwareError(f"display '{display.name}' did not keep the frame it was shown")
    display.show(np.zeros_like(pattern))
    return {"name": display.name, "resolution": [display.width, display.height]}


def _camera(camera: Any) -> dict:
    exposure, gain = camera.exposure_us, camera.gain_db
    camera.set_gain(camera.gain_range_db[0])
    frame = camera.grab()
    if frame.data.shape != (camera.height, camera.width):
        raise HardwareError(f"camera '{camera.name}' returned a {frame.data.shape} frame")
    frames: list = []
    two = threading.Event()

    def on_frame(f) -> None:
        frames.append(f)
        if len(frames) >= 2:
            two.set()

    camera.start_stream(on_frame)
    try:
        if not two.wait(10.0):
            raise HardwareError(f"camera '{camera.name}' streamed {len(frames)} frame(s) in 10 s")
    finally:
        camera.stop_stream()
    camera.set_exposure(exposure)
    camera.set_gain(gain)
    return {
        "name": camera.name,
        "resolution": [camera.width, camera.height],
        "bit_depth": frame.bit_depth,
        "mean_dn": float(frame.data.mean()),
        "streamed_frames": len(frames),
    }


def _stage(stage: Any) -> dict:
    start = stage.position_mm
    low, high = stage.limits_mm
    step = STAGE_STEP_MM if start + STAGE_STEP_MM <= high else -STAGE_STEP_MM
    if not low <= start + step <= high:
        raise HardwareError(f"stage '{stage.name}' has no room for a {STAGE_STEP_MM} mm test move")
    stage.move_to(start + step)
    stage.wait(60.0)
    moved = stage.position_mm - start
    stage.move_to(start)
    stage.wait(60.0)
    if abs(moved - step) > 0.01:
        raise HardwareError(f"stage '{stage.name}' moved {moved:.4f} mm when asked {step} mm")
    return {"name": stage.name, "kind": stage.kind, "position_mm": stage.position_mm}


def _probe(probe: Any) -> dict:
    reading = probe.read()
    if not -40.0 <= reading.celsius <= 100.0:
        raise HardwareError(f"probe '{probe.name}' reads an implausible {reading.celsius} deg C")
    return {"name": probe.name, "celsius": reading.celsius}


def _radiometer(radiometer: Any) -> dict:
    reading = radiometer.read()
    if not np.isfinite(reading.watts) or abs(reading.watts) > 10.0:
        raise HardwareError(
            f"power meter '{radiometer.name}' reads an implausible {reading.watts!r} W; "
            "check its sensor head and zero it in the dark"
        )
    return {
        "name": radiometer.name,
        "watts": reading.watts,
        "wavelength_nm": reading.wavelength_nm,
        "aperture_mm": reading.aperture_mm,
    }


TESTS = {"display": _display, "camera": _camera, "probe": _probe, "radiometer": _radiometer}


def run_selftest(
    profile: str, seed: int | None = None, operator: OperatorPrompt | None = None
) -> dict:
    """Open each device of the profile on its own and exercise it.

    Returns {"profile", "ok", "devices": {"display"|"stage.<role>"|"probe"|"camera": {"ok", ...
    or "error"}}}; a malformed profile gives ok False and "error" with no devices.
    """
    try:
        parsed = parse_profile(profile, seed=seed, operator=operator)
    except HardwareError as error:
        return {"profile": profile, "ok": False, "error": str(error), "devices": {}}
    devices: dict[str, dict] = {}
    opened: dict[str, Any] = {}
    for key, opener in parsed.openers.items():
        try:
            opened[key] = opener()
        except HardwareError as error:
            devices[key] = {"ok": False, "driver": parsed.ctx.drivers[key], "error": str(error)}
    try:
        sim = parsed.ctx.sim
        if sim is not None and len(opened) == len(parsed.openers):
            stages = {k[6:]: d for k, d in opened.items() if k.startswith("stage.")}
            sim.connect(stages, opened["probe"])
        for key, device in opened.items():
            test = _stage if key.startswith("stage.") else TESTS[key]
            try:
                devices[key] = {"ok": True, "driver": parsed.ctx.drivers[key], **test(device)}
            except HardwareError as error:
                devices[key] = {"ok": False, "driver": parsed.ctx.drivers[key], "error": str(error)}
    finally:
        for device in opened.values():
            with contextlib.suppress(HardwareError, AttributeError):
                device.close()
    ordered = {key: devices[key] for key in parsed.openers}
    ok = all(entry["ok"] for entry in ordered.values())
    return {"profile": profile, "bench": parsed.name, "ok": ok, "devices": ordered}
