"""Bench self-test: exercise every device of a profile and report, per device, ok or the error."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from hardware.base import Bench, HardwareError, OperatorPrompt
from hardware.profile import load_bench

STAGE_STEP_MM = 0.5


def _check(report: dict, device: str, test: Callable[[], dict]) -> None:
    try:
        report[device] = {"ok": True, **test()}
    except HardwareError as error:
        report[device] = {"ok": False, "error": str(error)}


def _display(bench: Bench) -> dict:
    d = bench.display
    dtype = np.uint8 if d.bit_depth <= 8 else np.uint16
    pattern = ((np.indices((d.height, d.width)).sum(axis=0) // 64) % 2).astype(dtype) * 100
    d.show(pattern)
    if not np.array_equal(d.current_frame(), pattern):
        raise HardwareError(f"display '{d.name}' did not keep the frame it was shown")
    d.show(np.zeros_like(pattern))
    return {"name": d.name, "resolution": [d.width, d.height], "bit_depth": d.bit_depth}


def _camera(bench: Bench) -> dict:
    cam = bench.camera
    exposure, gain = cam.exposure_us, cam.gain_db
    cam.set_exposure(float(np.clip(exposure, *cam.exposure_range_us)))
    cam.set_gain(cam.gain_range_db[0])
    frame = cam.grab()
    if frame.data.shape != (cam.height, cam.width):
        raise HardwareError(f"camera '{cam.name}' returned a {frame.data.shape} frame")
    arrived = threading.Event()
    frames: list = []

    def on_frame(f) -> None:
        frames.append(f)
        if len(frames) >= 2:
            arrived.set()

    cam.start_stream(on_frame)
    try:
        if not arrived.wait(10.0):
            raise HardwareError(f"camera '{cam.name}' streamed {len(frames)} frame(s) in 10 s")
    finally:
        cam.stop_stream()
    cam.set_exposure(exposure)
    cam.set_gain(gain)
    return {
        "name": cam.name,
        "resolution": [cam.width, cam.height],
        "bit_depth": frame.bit_depth,
        "mean_dn": float(frame.data.mean()),
        "streamed_frames": len(frames),
    }


def _stage(bench: Bench, role: str) -> dict:
    stage = bench.stages[role]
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


def _probe(bench: Bench) -> dict:
    reading = bench.probe.read()
    if not -40.0 <= reading.celsius <= 100.0:
        raise HardwareError(f"probe '{bench.probe.name}' reads {reading.celsius} deg C")
    return {"name": bench.probe.name, "celsius": reading.celsius}


def run_selftest(
    profile: str, seed: int | None = None, operator: OperatorPrompt | None = None
) -> dict:
    """Open the profile and exercise each device; `ok` is True when every device passed."""
    report: dict = {"profile": profile}
    try:
        bench = load_bench(profile, seed=seed, operator=operator)
    except HardwareError as error:
        return {**report, "ok": False, "error": str(error), "devices": {}}
    devices: dict = {}
    try:
        _check(devices, "display", lambda: _display(bench))
        _check(devices, "camera", lambda: _camera(bench))
        for role in bench.stages:
            _check(devices, f"stage.{role}", lambda role=role: _stage(bench, role))
        _check(devices, "probe", lambda: _probe(bench))
    finally:
        bench.close()
    ok = all(entry["ok"] for entry in devices.values())
    return {**report, "bench": bench.name, "ok": ok, "devices": devices}
