"""A campaign's output directory: its manifest, its frame log and the files each logged frame names.

`campaign.json` records the spec, the bench and the calibration a campaign was made with (a run
goes on only with the same ones). `frames.jsonl` holds one JSON line per completed frame, with the
size and SHA-256 of the files it wrote, so a resume redoes a frame whose file is missing or was
changed instead of counting it done.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign.spec import CampaignSpec
from retina_gui.core.storage.atomic import write_text_atomic

MANIFEST = "campaign.json"
LOG = "frames.jsonl"
MANIFEST_KIND = "retina-campaign"
FRAME_FILES = ("camera_frame", "display_frame")  # the log entry's keys naming the frame's files


@dataclass(frozen=True)
class Manifest:
    """What `campaign.json` records."""

    spec: dict
    bench: dict
    exposure_us: float
    pixel_response_e_per_us: float | None = None  # a sky campaign's measured display response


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
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        response = document.get("pixel_response_e_per_us")
        manifest = Manifest(
            dict(document["spec"]),
            dict(document["bench"]),
            float(document["exposure_us"]),
            None if response is None else float(response),
        )
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError):
        raise RetinaError(
            f"{path} is not a campaign manifest; choose a new output directory"
        ) from None
    if document.get("kind") != MANIFEST_KIND:
        raise RetinaError(f"{path} is not a campaign manifest; choose a new output directory")
    return manifest


def write_manifest(
    out: Path,
    spec: CampaignSpec,
    bench_info: dict,
    exposure_us: float,
    pixel_response_e_per_us: float | None = None,
) -> None:
    manifest = {
        "kind": MANIFEST_KIND,
        "format_version": 1,
        "spec": spec.to_dict(),
        "bench": bench_info,
        "exposure_us": exposure_us,
    }
    if pixel_response_e_per_us is not None:
        manifest["pixel_response_e_per_us"] = pixel_response_e_per_us
    write_text_atomic(out / MANIFEST, json.dumps(manifest, indent=1))


def parse_log(out: Path) -> tuple[dict[int, dict], int]:
    """The frames logged in `out` by index, and the number of lines that are not a frame entry
    (a line cut short by a crash); reads only."""
    try:
        lines = (out / LOG).read_text(encoding="utf-8", errors="replace").splitlines()
    except FileNotFoundError:
        return {}, 0
    entries: dict[int, dict] = {}
    for line in lines:
        try:
            entry = json.loads(line)
            entries[int(entry["frame"])] = entry
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue
    return entries, len(lines) - len(entries)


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
