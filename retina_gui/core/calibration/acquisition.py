"""Acquisition of displayed patterns: show, grab, centroid, write each result as it arrives.

Each job (a name and a display frame) is shown and grabbed once; its spots go to
`<session>/<name>.npz` at once, so an interrupted acquisition resumes where it stopped (a
`session.json` manifest checks that the directory holds the same jobs). A progress callback and a
cancel flag (threading.Event) serve the GUI; a lost device is retried once.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hardware.base import Bench, DeviceLostError, Frame, OperationCancelledError
from retina_gui import __version__
from retina_gui.core.errors import RetinaError
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.auto_exposure import saturation_dn
from retina_gui.core.imaging.centroids import Spots, detect_spots
from retina_gui.core.storage.atomic import atomic_path, write_text_atomic
from retina_gui.core.storage.lock import directory_lock
from retina_gui.core.storage.schema import check_array, is_number, read_json, read_npz

FORMAT_VERSION = 1
MANIFEST = "session.json"
Progress = Callable[[int, int, str], None]  # (done, total, job name)
SPOT_TOLERANCE = 0.2  # relative: spot peaks vary from dot to dot more than a frame percentile
SPOT_ARRAYS = ("xy_px", "flux_dn", "peak_dn", "area_px", "snr", "rejected_xy_px", "rejected_reason")


@dataclass(frozen=True)
class DisplayJob:
    """One frame to display and acquire."""

    name: str
    frame: NDArray

    def digest(self) -> str:
        return hashlib.sha256(np.ascontiguousarray(self.frame).tobytes()).hexdigest()[:16]


@dataclass(frozen=True)
class Capture:
    """The spots of one acquired job, with the acquisition's conditions."""

    name: str
    spots: Spots
    exposure_us: float
    temperature_c: float
    timestamp: float


def spots_for(frame: Frame) -> Spots:
    """Spots of a camera frame, saturation at the frame's full scale."""
    return detect_spots(frame.data, saturation_dn=saturation_dn(frame.bit_depth))


def show_and_grab(bench: Bench, image: NDArray, settle_s: float | None = None) -> Frame:
    """Display `image`, wait `settle_s` on the bench's clock (None: the bench's settle time,
    Bench.settle_time), then grab; one retry when a device is lost mid-way."""

    def once() -> Frame:
        bench.display.show(image)
        bench.wait(bench.settle_time() if settle_s is None else settle_s)
        return bench.camera.grab()

    try:
        return once()
    except DeviceLostError:
        return once()


def auto_expose(
    bench: Bench,
    image: NDArray,
    target_fraction: float = 0.6,
    max_steps: int = 6,
    saturated_share: float = 0.0,
) -> float:
    """Show `image` and set the exposure so the brightest spots peak near target_fraction of full
    scale, no more than `saturated_share` of them clipped (the spot criterion of
    `auto_exposure.auto_expose`); returns the exposure (us)."""
    return auto_exposure.auto_expose(
        bench.camera,
        target_fraction,
        tolerance=SPOT_TOLERANCE,
        max_iterations=max_steps,
        criterion="spots",
        grab=lambda: show_and_grab(bench, image),
        saturated_share=saturated_share,
    ).exposure_us


def _has_captures(session: Path) -> bool:
    """Whether any job of the session was acquired (its capture file written)."""
    return any(not p.name.endswith(".frame.npz") for p in session.glob("*.npz"))


def session_exposure(bench: Bench, image: NDArray, session_dir: str | Path | None) -> float:
    """The exposure of a session being resumed (set on the camera), else a fresh auto exposure.

    A session with no capture yet is exposed afresh, as an uninterrupted run is: on the twin the
    same frames then follow, and on a bench the light of now."""
    session = Path(session_dir) if session_dir is not None else None
    manifest = session / MANIFEST if session is not None else None
    if manifest is not None and manifest.exists() and _has_captures(session):
        settings = session_manifest(manifest).get("settings")
        exposure = settings.get("exposure_us") if isinstance(settings, dict) else None
        if not is_number(exposure, positive=True):
            raise RetinaError(
                f"{manifest} records no exposure (settings.exposure_us); choose a new session "
                "directory"
            )
        bench.camera.set_exposure(float(exposure))
        return float(exposure)
    return auto_expose(bench, image)


def session_manifest(path: Path) -> dict:
    """A session's manifest (bounded, UTF-8, a JSON object); RetinaError naming it otherwise."""
    document = read_json(path, "calibration session manifest")
    if not isinstance(document, dict):
        raise RetinaError(f"{path} is not a session manifest; choose a new session directory")
    return document


def _save_spots(path: Path, capture: Capture) -> None:
    arrays = {key: getattr(capture.spots, key) for key in SPOT_ARRAYS}
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.savez(  # a capture file is complete or absent, never half-written
            stream,
            format_version=FORMAT_VERSION,
            workbench_version=__version__,
            background_dn=capture.spots.background_dn,
            noise_dn=capture.spots.noise_dn,
            exposure_us=capture.exposure_us,
            temperature_c=capture.temperature_c,
            timestamp=capture.timestamp,
            **arrays,
        )


def load_capture(path: Path) -> Capture:
    """Read a capture written by the acquisition, every array checked (storage.schema); a
    RetinaError naming the file and the array otherwise."""
    data = read_npz(path, "calibration capture")
    advice = "delete it to acquire that pattern again"

    def array(name: str, kinds: str, shape: tuple, **checks) -> np.ndarray:
        if name not in data:
            raise RetinaError(f"{path}: no {name!r} array; {advice}")
        return check_array(path, name, data[name], kinds, shape, advice=advice, **checks)

    def number(name: str, **checks) -> float:
        return float(array(name, "fiu", (), **checks))

    version = int(array("format_version", "iu", ()))
    if version != FORMAT_VERSION:
        raise RetinaError(
            f"{path} has format_version {version}; expected {FORMAT_VERSION}: acquire again "
            "into a new session directory"
        )
    xy = array("xy_px", "f", (None, 2))
    n = len(xy)
    spots = Spots(
        xy_px=xy,
        flux_dn=array("flux_dn", "f", (n,)),
        peak_dn=array("peak_dn", "f", (n,)),
        area_px=array("area_px", "iu", (n,), minimum=0),
        snr=array("snr", "f", (n,)),
        rejected_xy_px=array("rejected_xy_px", "f", (None, 2)),
        rejected_reason=array("rejected_reason", "U", (len(data.get("rejected_xy_px", ())),)),
        background_dn=number("background_dn"),
        noise_dn=number("noise_dn", minimum=0.0),
    )
    return Capture(
        path.stem,
        spots,
        number("exposure_us", positive=True),
        number("temperature_c"),
        number("timestamp", minimum=0.0),
    )


def _kept_capture(path: Path) -> Capture | None:
    """The capture in `path`, or None when it cannot be read: it is set aside as
    <name>.corrupt (kept for a look) and its pattern acquired again."""
    try:
        return load_capture(path)
    except RetinaError:
        path.replace(path.with_suffix(".corrupt"))
        return None


def _check_manifest(session: Path, jobs: Sequence[DisplayJob], settings: dict) -> None:
    manifest = {
        "format_version": FORMAT_VERSION,
        "jobs": {job.name: job.digest() for job in jobs},
        "settings": settings,
    }
    path = session / MANIFEST
    if path.exists() and _has_captures(session):  # without captures, a session starts anew
        try:
            existing = session_manifest(path)
        except RetinaError:  # damaged: not this acquisition's, whatever it was
            existing = None
        if existing is not None:
            existing.pop("workbench_version", None)  # a newer workbench may resume it
        if existing != manifest:
            raise RetinaError(
                f"{session} holds a different acquisition (other patterns, bench or settings); "
                "choose a new session directory or empty this one"
            )
    else:
        written = {**manifest, "workbench_version": __version__}
        write_text_atomic(path, json.dumps(written, indent=1))


def acquire(
    bench: Bench,
    jobs: Sequence[DisplayJob],
    session_dir: str | Path | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    save_frames: bool = False,
    settings: dict | None = None,
    settle_s: float | None = None,
) -> list[Capture]:
    """Show, grab and centroid every job in order; resume from `session_dir` when given.

    `settings` (JSON-able: bench, seed, exposure, ...) goes into the manifest, so a session is
    only resumed with the same ones. OperationCancelledError when `cancel` is set between jobs.
    `settle_s` waits between showing a pattern and grabbing (None: the bench's settle time).
    """
    names = [job.name for job in jobs]
    if len(set(names)) != len(names):
        raise RetinaError("acquisition job names must be unique")
    if session_dir is None:
        return _acquire(bench, jobs, None, progress, cancel, save_frames, settle_s)
    session = Path(session_dir)
    with directory_lock(session, "a calibration acquisition"):  # one writer per session
        _check_manifest(session, jobs, settings or {})
        return _acquire(bench, jobs, session, progress, cancel, save_frames, settle_s)


def _acquire(
    bench: Bench,
    jobs: Sequence[DisplayJob],
    session: Path | None,
    progress: Progress | None,
    cancel: threading.Event | None,
    save_frames: bool,
    settle_s: float | None,
) -> list[Capture]:
    captures = []
    for done, job in enumerate(jobs):
        if cancel is not None and cancel.is_set():
            raise OperationCancelledError(
                f"acquisition cancelled after {done} of {len(jobs)} patterns; run it again with "
                "the same session directory to resume"
            )
        path = session / f"{job.name}.npz" if session is not None else None
        kept = _kept_capture(path) if path is not None and path.exists() else None
        if kept is not None:
            captures.append(kept)
        else:
            frame = show_and_grab(bench, job.frame, settle_s)
            capture = Capture(
                job.name,
                spots_for(frame),
                frame.exposure_us,
                bench.probe.read().celsius,
                frame.timestamp,
            )
            if path is not None:
                if save_frames:
                    frame_file = session / f"{job.name}.frame.npz"
                    with atomic_path(frame_file) as temporary, open(temporary, "wb") as stream:
                        np.savez_compressed(
                            stream,
                            format_version=FORMAT_VERSION,
                            workbench_version=__version__,
                            data=frame.data,
                            frame_id=frame.frame_id,
                            bit_depth=frame.bit_depth,
                        )
                _save_spots(path, capture)
            captures.append(capture)
        if progress is not None:
            progress(done + 1, len(jobs), job.name)
    return captures
