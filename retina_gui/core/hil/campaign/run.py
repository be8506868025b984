"""Run a campaign on a bench: show each compensated scene, grab, save, measure, log (section 6).

The output directory (see directory.py) holds `campaign.json`, per frame `frame-NNNN.tif` (the
camera frame, 16-bit, the scene truth in its metadata) and `display-NNNN.tif` (the display DN frame
shown), and `frames.jsonl`: one JSON line per frame, written as the frame completes. A second run
skips the frames logged whose files are there as written. On the twin a frame's draws depend on
the seed and the frame alone, so a resumed campaign equals one that never stopped.
"""

from __future__ import annotations

import errno
import hashlib
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tifffile

from hardware.base import Bench, DeviceLostError, OperationCancelledError, RadiometricCurve
from retina_gui.core.calibration.acquisition import auto_expose, show_and_grab
from retina_gui.core.calibration.bench_match import bench_seed, check_calibration_bench
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.projection import camera_los
from retina_gui.core.calibration.statistics import angular_error_arcsec, summary
from retina_gui.core.compensation.health import (
    HEALTH_RATIO,
    CalibrationHealthError,
    check_health,
)
from retina_gui.core.compensation.pixelic import PixelicCompensator
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.algorithm import (
    ALGORITHM_TIMEOUT_S,
    algorithm_summary,
    run_algorithm,
)
from retina_gui.core.hil.campaign.directory import (
    LOG,
    Manifest,
    file_record,
    read_log,
    read_manifest,
    spec_refusal,
    write_manifest,
)
from retina_gui.core.hil.campaign.scene import CampaignScene, build_scene
from retina_gui.core.hil.campaign.sky import (
    SkyCampaign,
    SkyDisplay,
    SkyFrame,
    brightness_kept,
    sky_catalogue,
    sky_display,
    sky_radiometry,
)
from retina_gui.core.hil.campaign.spec import CampaignSpec
from retina_gui.core.hil.limb import camera_limb, limb_errors
from retina_gui.core.hil.preview import EXTENDED_TARGET_LEVEL
from retina_gui.core.hil.scenes import MoonScene, StarField
from retina_gui.core.hil.sky import FrameScore, attitude_summary, write_attitude_figures
from retina_gui.core.hil.sky_scene import (
    display_range_warning,
)
from retina_gui.core.hil.stars import STAR_SATURATED_SHARE, star_errors
from retina_gui.core.imaging import auto_exposure
from retina_gui.core.imaging.auto_exposure import saturation_dn
from retina_gui.core.imaging.centroids import detect_spots
from retina_gui.core.storage.atomic import (
    DiskFullError,
    atomic_path,
    disk_full_message,
    free_mb,
)
from retina_gui.core.storage.frames import save_frame_tiff
from retina_gui.core.storage.lock import directory_lock

FRAME_MB = 2.0  # a camera frame and its display frame on disk (deflated 16-bit 2048x1536 + DN)
Progress = Callable[[int, int], None]  # (frames done, frames in the campaign)
FrameDone = Callable[[dict, np.ndarray], None]  # (the frame's log entry, its camera pixels)


def bench_identity(bench: Bench, calibration: Calibration) -> dict[str, Any]:
    """What a campaign directory must be resumed with: the bench and the calibration used."""
    document = json.dumps(calibration.to_dict(), sort_keys=True).encode()
    return {
        "bench_name": bench.name,
        "seed": bench_seed(bench),
        "camera": bench.camera.name,
        "display": bench.display.name,
        "calibration_sha256": hashlib.sha256(document).hexdigest()[:16],
    }


def _open_manifest(out: Path, spec: CampaignSpec, bench_info: dict) -> Manifest | None:
    """The manifest of a campaign being resumed or extended (None: a new campaign); RetinaError
    when the directory holds another campaign, or one of another bench or calibration."""
    manifest = read_manifest(out)
    if manifest is None:
        return None
    refusal = spec_refusal(manifest.spec, spec, out)
    if refusal is not None:
        raise RetinaError(refusal)
    if manifest.bench != bench_info:
        raise RetinaError(
            f"{out} holds a campaign with another bench or calibration; resume it with the same "
            "bench and calibration, or choose a new output directory"
        )
    if manifest.spec["frames"] != spec.frames:  # extended: the manifest says so from now on
        write_manifest(
            out,
            spec,
            bench_info,
            manifest.exposure_us,
            manifest.pixel_response_e_per_us,
            manifest.display_brightness,
            manifest.pupil_w_m2_per_pixel,
        )
    return manifest


def _display_fields(setting: SkyDisplay | None) -> tuple[float | None, float, float | None]:
    """The manifest's pixel response, display brightness and pupil reading of a sky campaign's
    setting."""
    if setting is None:
        return None, 1.0, None
    return setting.pixel_response_e_per_us, setting.brightness, setting.pupil_w_m2_per_pixel


def _expose(bench: Bench, spec: CampaignSpec, first: CampaignScene) -> float:
    """The campaign's fixed exposure: the spec's, or auto-exposed once on the first frame."""
    if spec.exposure_us is not None:
        bench.camera.set_exposure(spec.exposure_us)
        return spec.exposure_us
    if spec.kind in ("stars", "sky"):
        return auto_expose(bench, first.display_dn, saturated_share=STAR_SATURATED_SHARE)
    bench.show(first.display_dn)
    return auto_exposure.auto_expose(bench.camera, EXTENDED_TARGET_LEVEL).exposure_us


def _measure(
    calibration: Calibration,
    scene: CampaignScene,
    data: np.ndarray,
    bits: int,
    sky: SkyCampaign | None,
) -> dict:
    """Per-frame statistics and the errors behind them (arcsec and camera px, non-negative)."""
    try:
        if isinstance(scene.truth, SkyFrame):
            spots = detect_spots(data, saturation_dn=saturation_dn(bits))
            return sky.measure(scene.truth, data, bits, spots)
        if isinstance(scene.truth, StarField):
            errors = star_errors(calibration, scene.truth, data, bits)
            return {
                "statistics": errors.statistics | scene.lost,
                "errors_arcsec": errors.error_arcsec.tolist(),
                "errors_px": np.linalg.norm(errors.error_px, axis=1).tolist(),
            }
        limb = limb_errors(calibration, scene.truth, data)
        return {
            "statistics": limb.statistics,
            "errors_arcsec": np.abs(limb.offset_arcsec).tolist(),
            "errors_px": np.abs(limb.offset_px).tolist(),
        }
    except RetinaError as error:  # a frame that cannot be measured is logged, not fatal
        failed = {"measurement_error": str(error), "errors_arcsec": [], "errors_px": []}
        return failed | ({"statistics": dict(scene.lost)} if scene.lost else {})


def _run_frame(
    bench: Bench,
    calibration: Calibration,
    spec: CampaignSpec,
    out: Path,
    scene: CampaignScene,
    index: int,
    sky: SkyCampaign | None,
) -> tuple[dict, np.ndarray]:
    """Show, grab, save and measure one frame; its log entry and the camera pixels."""
    display_name = f"display-{index:04d}.tif"
    with atomic_path(out / display_name) as temporary:
        tifffile.imwrite(temporary, scene.display_dn, compression="zlib")
    frame = show_and_grab(bench, scene.display_dn, spec.settle_s)
    frame_name = f"frame-{index:04d}.tif"
    save_frame_tiff(
        out / frame_name,
        frame,
        campaign_frame=index,
        scene=spec.kind,
        compensation=spec.compensation,
        display_frame=display_name,
        truth=scene.metadata,
    )
    entry = {
        "frame": index,
        "camera_frame": frame_name,
        "display_frame": display_name,
        "exposure_us": frame.exposure_us,
        "files": {name: file_record(out / name) for name in (frame_name, display_name)},
        "timestamp": frame.timestamp,
        "temperature_c": bench.probe.read().celsius,
    }
    if sky is not None:
        entry |= sky.truth(scene.truth)
    if isinstance(scene.truth, MoonScene):
        entry["limb_camera_ellipse"] = limb_truth(calibration, scene.truth)
    measured = _measure(calibration, scene, frame.data, frame.bit_depth, sky)
    return entry | measured, frame.data


@dataclass(frozen=True)
class CampaignSummary:
    """The frames of a campaign and its campaign-wide error statistics."""

    kind: str
    frames: int
    out_dir: Path
    exposure_us: float
    per_frame: list[dict]  # frame index, file names and statistics, by frame
    errors_arcsec: dict | None  # p50/p95/p99/max over every star (or limb point) of every frame
    errors_px: dict | None
    frames_with_unmatched_stars: int
    failed_frames: list[int]  # frames whose measurement failed (logged with the reason)
    warnings: list[str] = field(default_factory=list)  # e.g. a calibration of another bench
    health: dict | None = None  # the calibration health check run before the frames, if any
    attitude: dict | None = None  # sky campaigns: the reference tracker's score (scoring)
    algorithm: dict | None = None  # the user's algorithm's score, when one ran (as attitude/limb)
    figures: list[str] = field(default_factory=list)  # sky campaigns: attitude error PNGs
    # stars drawn in the camera's field that the display could not show (sensor coverage)
    stars_off_screen: int = 0
    stars_saturated: int = 0  # shown and seen, but clipped at the campaign's exposure

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "kind": self.kind,
            "frames": self.frames,
            "out_dir": str(self.out_dir),
            "exposure_us": self.exposure_us,
            "errors_arcsec": self.errors_arcsec,
            "errors_px": self.errors_px,
            "frames_with_unmatched_stars": self.frames_with_unmatched_stars,
            "failed_frames": self.failed_frames,
            "stars_off_screen": self.stars_off_screen,
            "stars_saturated": self.stars_saturated,
            "warnings": self.warnings,
            "health": self.health,
            "attitude": self.attitude,
            "algorithm": self.algorithm,
            "figures": self.figures,
            "per_frame": self.per_frame,
        }


def summarise(
    spec: CampaignSpec, out: Path, exposure_us: float, log: dict[int, dict]
) -> CampaignSummary:
    """The summary of the logged frames."""
    entries = [log[k] for k in sorted(log)]
    keys = ("frame", "camera_frame", "statistics", "solution", "algorithm", "measurement_error")
    per_frame = [{key: e[key] for key in keys if key in e} for e in entries]
    arcsec = np.concatenate([np.asarray(e["errors_arcsec"], dtype=float) for e in entries] or [[]])
    px = np.concatenate([np.asarray(e["errors_px"], dtype=float) for e in entries] or [[]])
    unmatched = sum(1 for e in entries if (e.get("statistics") or {}).get("unmatched_stars", 0) > 0)
    off_screen = sum((e.get("statistics") or {}).get("stars_off_screen", 0) for e in entries)
    saturated = sum((e.get("statistics") or {}).get("saturated_stars", 0) for e in entries)
    return CampaignSummary(
        spec.kind,
        len(entries),
        out,
        exposure_us,
        per_frame,
        summary(arcsec) if arcsec.size else None,
        summary(px) if px.size else None,
        unmatched,
        [e["frame"] for e in entries if "measurement_error" in e],
        stars_off_screen=int(off_screen),
        stars_saturated=int(saturated),
        attitude=attitude_summary(logged_scores(entries)) if spec.kind == "sky" else None,
        algorithm=algorithm_summary(spec.kind, entries)
        if any("algorithm" in e for e in entries)
        else None,
    )


def logged_scores(entries: list[dict]) -> list[FrameScore]:
    """The attitude scores logged with sky frames (a frame that could not be measured: unsolved)."""
    return [FrameScore.from_dict(entry.get("solution")) for entry in entries]


def run_campaign(
    bench: Bench,
    calibration: Calibration,
    spec: CampaignSpec,
    out_dir: str | Path,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    on_frame: FrameDone | None = None,
    allow_other_bench: bool = False,
    health_ratio: float | None = HEALTH_RATIO,
    on_warning: Callable[[str], None] | None = None,
    algorithm: str | None = None,
    algorithm_timeout_s: float = ALGORITHM_TIMEOUT_S,
) -> CampaignSummary:
    """Run (or resume) `spec` on `bench` with `calibration`, writing into `out_dir`;
    `on_frame(entry, pixels)` hears of each frame once it is logged, before `progress`;
    `on_warning` of each warning when it arises, before any frame (the summary lists them too).
    `algorithm` (sky and Moon campaigns): the user's command run on each frame as it is logged
    (see algorithm.py), scored against the truth (on the sky, beside the reference tracker).

    Before any frame: a calibration of another bench is refused unless `allow_other_bench`
    (OtherBenchError), and, while frames remain, the calibration health check runs (skipped with
    `health_ratio` None) and CalibrationHealthError stops the campaign before its first grab.
    OperationCancelledError when `cancel` is set between frames; a device lost twice in a row
    (show_and_grab retries once) ends the run with DeviceLostError; both keep the frames done.
    """
    if algorithm is not None and spec.kind not in ("sky", "moon"):
        raise RetinaError(
            f"an algorithm under test is scored on sky and Moon campaigns; this is {spec.kind}"
        )
    warnings = check_calibration_bench(calibration, bench, allow_other_bench)
    out = Path(out_dir)
    # one writer per directory; the display's brightness as it was after
    with directory_lock(out, f"a {spec.kind} campaign"), brightness_kept(bench.display):
        bench_info = bench_identity(bench, calibration)
        manifest = _open_manifest(out, spec, bench_info)
        log, redone = read_log(out)
        warnings = [*warnings, *redone]
        exposure_us = setting = None
        if manifest is not None and log:  # else exposed afresh, as a run that never stopped is
            exposure_us = manifest.exposure_us
            if manifest.pixel_response_e_per_us is not None:
                setting = SkyDisplay(
                    manifest.display_brightness,
                    manifest.pixel_response_e_per_us,
                    manifest.pupil_w_m2_per_pixel,
                )
        needed_mb, free = (spec.frames - len(log)) * FRAME_MB, free_mb(out)
        if free < needed_mb:
            warnings = [
                *warnings,
                f"{out} has {free:.0f} MB free and the {spec.frames - len(log)} frames "
                f"left need about {needed_mb:.0f} MB: free some space, or the campaign will stop "
                "when the disk is full (the frames done are kept and resume)",
            ]
        if on_warning is not None:
            for warning in warnings:
                on_warning(warning)
        health = None
        if health_ratio is not None and len(log) < spec.frames:
            health = check_health(bench, calibration, max_ratio=health_ratio, cancel=cancel)
            if not health.ok:
                raise CalibrationHealthError(
                    f"{health.message}; no frame was acquired (to run the campaign anyway, raise "
                    "the health check's ratio or skip it)"
                )
        compensator = PixelicCompensator(calibration) if spec.kind == "moon" else None
        curve = bench.display.radiometry
        sky = None
        if spec.kind == "sky" and len(log) < spec.frames:
            catalogue = sky_catalogue(spec)
            setting = sky_display(bench, calibration, spec, catalogue, setting)
            radiometry = sky_radiometry(
                bench, spec, setting.pixel_response_e_per_us, setting.pupil_w_m2_per_pixel
            )
            sky = SkyCampaign(calibration, spec, radiometry, curve, catalogue)
            advice = display_range_warning(sky.radiometry, curve, sky.catalogue.magnitudes)
            if advice is not None:
                warnings = [*warnings, advice]
                if on_warning is not None:
                    on_warning(advice)
        if exposure_us is not None:
            bench.camera.set_exposure(exposure_us)
        with open(out / LOG, "a") as stream:
            for index in range(spec.frames):
                if index in log:
                    continue
                if cancel is not None and cancel.is_set():
                    raise OperationCancelledError(
                        f"campaign cancelled after {len(log)} of {spec.frames} frames; run it "
                        f"again with the same output directory ({out}) to resume"
                    )
                scene = _scene(calibration, spec, index, curve, compensator, sky, exposure_us)
                if exposure_us is None:
                    exposure_us = _expose(bench, spec, scene)
                    write_manifest(out, spec, bench_info, exposure_us, *_display_fields(setting))
                    scene = _scene(calibration, spec, index, curve, compensator, sky, exposure_us)
                try:
                    entry, pixels = _run_frame(bench, calibration, spec, out, scene, index, sky)
                    if algorithm is not None:
                        frame_path = out / entry["camera_frame"]
                        truth = entry.get("limb_camera_ellipse") or scene.truth.attitude
                        entry["algorithm"] = run_algorithm(
                            algorithm, frame_path, truth, algorithm_timeout_s
                        )
                except DeviceLostError as error:
                    raise DeviceLostError(
                        f"{error}; the campaign stopped with {len(log)} of {spec.frames} frames "
                        f"kept in {out}: reconnect and run it again with the same output directory"
                    ) from error
                try:
                    stream.write(json.dumps(entry) + "\n")
                    stream.flush()
                except OSError as error:
                    if error.errno == errno.ENOSPC:
                        raise DiskFullError(disk_full_message(out / LOG)) from error
                    raise
                log[index] = entry
                if on_frame is not None:
                    on_frame(entry, pixels)
                if progress is not None:
                    progress(len(log), spec.frames)
        summary = summarise(spec, out, exposure_us, log)
        figures = []
        if spec.kind == "sky" and summary.attitude and summary.attitude["cross_boresight_arcsec"]:
            ifov = calibration.statistics.get("camera_ifov_arcsec")
            paths = write_attitude_figures(out, "attitude", logged_scores(list(log.values())), ifov)
            figures = [str(path) for path in paths]
        return replace(
            summary,
            warnings=warnings,
            health=health.as_dict() if health else None,
            figures=figures,
        )


def limb_truth(calibration: Calibration, moon: MoonScene) -> dict:
    """The intended limb in the camera frame (camera px), as a Moon algorithm's ellipse is
    scored against it, with the angle one camera pixel subtends at its centre."""
    ellipse, _ = camera_limb(calibration, moon)
    centre = ellipse.centre_px
    los = camera_los(np.array([centre, centre + [1.0, 0.0]]), calibration.camera)
    return {
        "centre_px": centre.tolist(),
        "radii_px": ellipse.radii_px.tolist(),
        "angle_deg": ellipse.angle_deg,
        "arcsec_per_px": float(angular_error_arcsec(los[:1], los[1:])[0]),
    }


def _scene(
    calibration: Calibration,
    spec: CampaignSpec,
    index: int,
    curve: RadiometricCurve,
    compensator: PixelicCompensator | None,
    sky: SkyCampaign | None,
    exposure_us: float | None,
) -> CampaignScene:
    """Frame `index`'s scene (a sky frame's track spans the exposure: the camera's, until the
    campaign's is known)."""
    if sky is None:
        return build_scene(calibration, spec, index, curve, compensator)
    frame = sky.frame(index, exposure_us if exposure_us is not None else spec_exposure(spec))
    return CampaignScene(frame, frame.scene.display_dn, sky.truth(frame))


def spec_exposure(spec: CampaignSpec) -> float:
    """The exposure a spec asks for, or a nominal one for 'auto' (only a slew's smear uses it)."""
    return spec.exposure_us if spec.exposure_us is not None else 10_000.0
