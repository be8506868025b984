"""A campaign's output directory: its manifest, its frame log and the files each logged frame names.

`campaign.json` records the spec, the bench and the calibration a campaign was made with (a run
goes on only with the same ones). `frames.jsonl` holds one JSON line per completed frame, with the
size and SHA-256 of the files it wrote, so a resume redoes a frame whose file is missing or was
changed instead of counting it done.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hardware.config import read_bytes
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.spec import CampaignSpec
from retina_gui.core.storage.atomic import write_text_atomic
from retina_gui.core.storage.documents import document_header
from retina_gui.core.storage.schema import is_number, parse_json, read_json

MANIFEST = "campaign.json"
LOG = "frames.jsonl"
MANIFEST_KIND = "retina-campaign"
FRAME_FILES = ("camera_frame", "display_frame")
SOLUTION_ERRORS = ("cross_boresight_arcsec", "about_boresight_arcsec", "ape_arcsec")
MAX_LOG_BYTES = 2**30  # a log of ~10^5 sky frames  # the log entry's keys naming the frame's files


@dataclass(frozen=True)
class Manifest:
    """What `campaign.json` records."""

    spec: dict
    bench: dict
    exposure_us: float
    pixel_response_e_per_us: float | None = None  # a sky campaign's measured display response
    display_brightness: float = 1.0  # the display's luminance setting it was measured at
    pupil_w_m2_per_pixel: float | None = None  # the power meter's reading of a pixel there


def spec_refusal(recorded: Any, spec: CampaignSpec, out: Path) -> str | None:
    """Why `spec` cannot go on with the campaign whose spec `out` records (None: it can). Frame
    k is drawn from (seed, k) alone, so more frames extend a campaign; anything else, or fewer
    frames, is another campaign."""
    if not isinstance(recorded, dict):
        return f"{out / MANIFEST} records no spec; choose a new output directory"
    mine = spec.to_dict()
    if {**recorded, "frames": None} != {**mine, "frames": None}:
        return (
            f"{out} holds a campaign with another spec; resume it with the same spec (more "
            "frames extend it), or choose a new output directory"
        )
    if not isinstance(recorded.get("frames"), int) or spec.frames < recorded["frames"]:
        return (
            f"{out} holds a campaign of {recorded.get('frames')} frames; run it with at least "
            f"as many (more extend it), or choose a new output directory"
        )
    return None


def read_manifest(out: Path) -> Manifest | None:
    """The manifest of `out` (None: no campaign started there yet). RetinaError when it is not a
    campaign manifest, or when frames are logged in `out` but the manifest is gone (nothing
    then says which spec, bench and calibration made them)."""
    path = out / MANIFEST
    if not path.exists():
        logged = len(parse_log(out)[0])
        if logged:
            raise RetinaError(
                f"{out} holds {logged} logged frames but no {MANIFEST}, which says which spec, "
                f"bench and calibration made them: restore {path}, or choose a new output "
                "directory"
            )
        return None
    refused = f"{path} is not a campaign manifest; choose a new output directory"
    document = read_json(path, "campaign manifest")
    if not isinstance(document, dict) or document.get("kind") != MANIFEST_KIND:
        raise RetinaError(refused)
    spec, bench = document.get("spec"), document.get("bench")
    exposure, response = document.get("exposure_us"), document.get("pixel_response_e_per_us")
    if not (isinstance(spec, dict) and isinstance(spec.get("frames"), int)):
        raise RetinaError(f"{refused} (its spec is damaged)")
    if not isinstance(bench, dict):
        raise RetinaError(f"{refused} (its bench is damaged)")
    if not is_number(exposure, positive=True):
        raise RetinaError(f"{refused} (its exposure_us is not a positive number)")
    if response is not None and not is_number(response, positive=True):
        raise RetinaError(f"{refused} (its pixel_response_e_per_us is not a positive number)")
    brightness = document.get("display_brightness", 1.0)
    if not (is_number(brightness, positive=True) and brightness <= 1.0):
        raise RetinaError(f"{refused} (its display_brightness is not in (0, 1])")
    pupil = document.get("pupil_w_m2_per_pixel")
    if pupil is not None and not is_number(pupil, positive=True):
        raise RetinaError(f"{refused} (its pupil_w_m2_per_pixel is not a positive number)")
    return Manifest(
        spec,
        bench,
        float(exposure),
        None if response is None else float(response),
        float(brightness),
        None if pupil is None else float(pupil),
    )


def write_manifest(
    out: Path,
    spec: CampaignSpec,
    bench_info: dict,
    exposure_us: float,
    pixel_response_e_per_us: float | None = None,
    display_brightness: float = 1.0,
    pupil_w_m2_per_pixel: float | None = None,
) -> None:
    manifest = {
        **document_header(MANIFEST_KIND, 1),
        "spec": spec.to_dict(),
        "bench": bench_info,
        "exposure_us": exposure_us,
    }
    if pixel_response_e_per_us is not None:
        manifest["pixel_response_e_per_us"] = pixel_response_e_per_us
        manifest["display_brightness"] = display_brightness
    if pupil_w_m2_per_pixel is not None:
        manifest["pupil_w_m2_per_pixel"] = pupil_w_m2_per_pixel
    write_text_atomic(out / MANIFEST, json.dumps(manifest, indent=1))


def parse_log(out: Path) -> tuple[dict[int, dict], int]:
    """The frames logged in `out` by index, and the number of lines that are not a sound frame
    entry (a line cut short by a crash, or damaged): those frames are acquired again; reads only.
    """
    if not (out / LOG).is_file():
        return {}, 0
    data = read_bytes(out / LOG, "campaign log", RetinaError, MAX_LOG_BYTES)
    lines = data.decode("utf-8", errors="replace").splitlines()
    entries: dict[int, dict] = {}
    for line in lines:
        try:
            entry = parse_json(line, f"{out / LOG}", "campaign log line")
        except RetinaError:
            continue
        if entry_problem(entry) is None:
            entries[entry["frame"]] = entry
    return entries, len(lines) - len(entries)


def entry_problem(entry: Any) -> str | None:
    """What makes a log line unusable by the runner and its summary (None: nothing)."""
    if not isinstance(entry, dict):
        return "not a JSON object"
    frame = entry.get("frame")
    if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
        return "no frame index"
    for key in ("errors_arcsec", "errors_px"):
        values = entry.get(key)
        if not isinstance(values, list) or not all(is_number(v, 0.0) for v in values):
            return f"{key} is not a list of non-negative numbers"
    if not is_number(entry.get("exposure_us"), positive=True):
        return "no exposure"
    if not isinstance(entry.get("statistics", {}), (dict, type(None))):
        return "statistics is not an object"
    if not isinstance(entry.get("measurement_error", ""), str):
        return "measurement_error is not text"
    solution = entry.get("solution")
    if solution is not None:
        if not isinstance(solution, dict) or not isinstance(solution.get("solved"), bool):
            return "solution is not an object saying whether the frame was solved"
        errors = (solution.get(k) for k in SOLUTION_ERRORS)
        if solution["solved"] and not all(is_number(v, 0.0) for v in errors):
            return "a solved frame's errors are not non-negative numbers"
    if "attitude_icrs_to_camera_quat" in entry:
        q = entry["attitude_icrs_to_camera_quat"]
        if not isinstance(q, list) or len(q) != 4 or not all(is_number(v) for v in q):
            return "its attitude is not 4 numbers"
        if abs(math.hypot(*q) - 1.0) > 1e-6:
            return "its attitude is not a unit quaternion"
    return None


def file_record(path: Path) -> dict:
    """Size and SHA-256 of a file a frame wrote, as its log entry keeps them."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return {"bytes": path.stat().st_size, "sha256": digest.hexdigest()}


def frame_problem(out: Path, entry: dict) -> str | None:
    """What is wrong with the files a logged frame names (None: each is there as written; a line
    of a campaign logged before sizes and checksums were recorded is checked for the files)."""
    records = entry.get("files", {})
    for key in FRAME_FILES:
        name = entry.get(key)
        if not isinstance(name, str) or Path(name).name != name:
            return f"its log line names no {key.replace('_', ' ')}"
        path = out / name
        if not path.is_file():
            return f"{name} is missing"
        if "files" not in entry:
            continue
        if not isinstance(records, dict) or not isinstance(records.get(name), dict):
            return f"its log line records no size and checksum of {name}"
        if path.stat().st_size != records[name].get("bytes"):
            return f"{name} does not have the size it was written with"
        if file_record(path) != records.get(name):
            return f"{name} was changed since it was written (its checksum differs)"
    return None


def read_log(out: Path) -> tuple[dict[int, dict], list[str]]:
    """The frames logged in `out` whose files are there as written, and a line for each frame to
    be acquired again because they are not. The log is rewritten (atomically) without such
    frames and without lines cut short by a crash, before anything is appended to it."""
    entries, broken = parse_log(out)
    redo = []
    for index in sorted(entries):
        problem = frame_problem(out, entries[index])
        if problem is not None:
            del entries[index]
            redo.append(f"frame {index} is acquired again: {problem}")
    if broken or redo:
        text = "".join(json.dumps(entries[k]) + "\n" for k in sorted(entries))
        write_text_atomic(out / LOG, text)
    return entries, redo
