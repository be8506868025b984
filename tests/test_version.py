"""`retina --version` says the installed package's version, the one the CHANGELOG releases."""

import re
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from retina_gui import __version__
from retina_gui.cli import main
from retina_gui.core.errors import RetinaError

ROOT = Path(__file__).resolve().parents[1]

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib


def test_version_is_the_package_metadata(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"retina {version('retina-workbench')}\n"
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert __version__ == pyproject["project"]["version"]


def test_the_changelog_keeps_a_changelog_and_releases_this_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    releases = re.findall(r"^## \[([^\]]+)\](?: - (\d{4}-\d{2}-\d{2}))?$", text, re.MULTILINE)
    assert releases[0] == ("Unreleased", "")
    assert releases[1][0] == __version__ and releases[1][1]  # the newest release, dated
    sections = re.findall(r"^### (\w+)$", text, re.MULTILINE)
    assert set(sections) <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}


def written_files(tmp_path: Path) -> dict[str, Path]:
    """One file of each kind the workbench writes, from small inputs."""
    import numpy as np
    from storage.test_atomic import small_calibration

    from hardware.base import Frame
    from retina_gui.core.compensation.drift_file import DriftSettings, drift_document, write_drift
    from retina_gui.core.design.facility import load_design, save_design
    from retina_gui.core.hil.campaign.directory import write_manifest
    from retina_gui.core.hil.campaign.spec import load_campaign_spec
    from retina_gui.core.storage.frames import save_frame_tiff
    from retina_gui.core.storage.session_log import SessionLog
    from retina_gui.ui.session import Session, save_session

    calibration = small_calibration(1)
    frame = Frame(np.zeros((4, 6), np.uint16), 1.0, 1000.0, 0.0, 1, 12)
    log = SessionLog.create(tmp_path / "logs", bench="sim")
    log.close()
    spec = load_campaign_spec(ROOT / "resources" / "campaigns" / "stars-subpixel.toml")
    write_manifest(tmp_path, spec, {"name": "sim"}, 1000.0)
    drift = drift_document(DriftSettings(3, 60.0, "subpixel", 50), calibration, [], [])
    files = {
        "calibration": calibration.save(tmp_path / "calibration.json"),
        "frame": save_frame_tiff(tmp_path / "frame.tif", frame),
        "session log": log.path,
        "session": tmp_path / "session.json",
        "campaign manifest": tmp_path / "campaign.json",
        "drift": write_drift(tmp_path / "drift.json", drift),
        "design": tmp_path / "design.toml",
    }
    save_session(files["session"], Session())
    save_design(load_design(ROOT / "resources" / "designs" / "retina-final.toml"), files["design"])
    return files


def test_every_file_written_names_the_workbench_version(tmp_path):
    import json

    import tifffile

    from retina_gui.core.calibration.calibration_file import load_calibration
    from retina_gui.core.compensation.drift_file import load_drift
    from retina_gui.core.design.facility import load_design
    from retina_gui.core.storage.frames import load_frame_tiff
    from retina_gui.core.storage.session_log import read_session_log
    from retina_gui.ui.session import load_session

    files = written_files(tmp_path)
    for kind, path in files.items():
        if kind == "design":
            found = tomllib.loads(path.read_text())["workbench_version"]
        elif kind == "frame":
            with tifffile.TiffFile(path) as tiff:
                found = json.loads(tiff.pages[0].description)["workbench_version"]
        else:
            found = json.loads(
                path.read_text().splitlines()[0] if kind == "session log" else path.read_text()
            )["workbench_version"]
        assert found == __version__, kind
    # and every reader takes its own files back
    load_calibration(files["calibration"]), load_frame_tiff(files["frame"])
    read_session_log(files["session log"]), load_session(files["session"])
    load_drift(files["drift"]), load_design(files["design"])


def test_files_older_than_the_version_key_still_load(tmp_path):
    import json

    from retina_gui.core.calibration.calibration_file import load_calibration
    from retina_gui.ui.session import load_session

    files = written_files(tmp_path)
    for kind, reader in (("calibration", load_calibration), ("session", load_session)):
        document = json.loads(files[kind].read_text())
        del document["workbench_version"]
        files[kind].write_text(json.dumps(document))
        reader(files[kind])
    document = json.loads(files["calibration"].read_text())
    document["workbench_version"] = 7
    files["calibration"].write_text(json.dumps(document))
    with pytest.raises(RetinaError, match="workbench_version"):  # not text: a damaged file
        load_calibration(files["calibration"])
