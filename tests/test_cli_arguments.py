"""Every bad argument of every `retina` command: exit 2, one readable line, nothing started.

The commands run in-process with the bench and every long computation replaced by a tripwire,
so a refusal that comes only after a device opened or a computation started fails the case.
Paths are written {name}: a file of the `files` fixture, or {tmp} for a fresh directory.
"""

import importlib
import json
import os
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import tifffile

from hardware.base import CameraIntrinsics
from hardware.config import RESOURCES
from retina_gui.cli import main
from retina_gui.core.calibration.calibration_file import Calibration
from retina_gui.core.calibration.error_model import fit_error_model
from retina_gui.core.calibration.projection import ScreenCamera
from retina_gui.core.design.facility import DESIGN_DIR
from retina_gui.core.radiometry.emission import EmissionMap
from retina_gui.core.radiometry.radiometric_file import CameraLinearity, Radiometry, save_radiometry
from retina_gui.core.radiometry.response import DisplayResponse

TRIPWIRES = {
    "retina_gui.cli.bench": ("load_bench", "run_selftest"),
    "retina_gui.cli.calibration": (
        "load_bench",
        "calibrate_bench",
        "validate_bench",
        "validate_radiometry",
        "monitor_drift",
        "write_drift",
    ),
    "retina_gui.cli.campaign": ("load_bench", "run_campaign"),
    "retina_gui.cli.radiometry": ("load_bench", "measure_radiometry", "save_radiometry"),
    "retina_gui.cli.doctor": ("run_doctor",),
    "retina_gui.cli.design": (
        "design_search",
        "spot_diagram",
        "focus_facility",
        "spot_table",
        "save_design",
    ),
    "retina_gui.cli.optics": ("feasibility_map", "camera_envelope", "evaluate_design"),
    "retina_gui.core.compensation.pixelic": ("PixelicCompensator",),
    "retina_gui.core.compensation.radiometric": ("RadiometricCompensator",),
}

COMMANDS = {"paraxial", "feasibility", "envelope", "spot", "design-search", "calibrate"}
COMMANDS |= {"validate", "drift", "compensate", "campaign", "bench", "sim", "doctor", "radiometry"}
COMMANDS |= {"selftest", "check", "list", "truth", "radiometer"}  # the actions of bench and sim
CALIB = ["--calibration", "{calib}"]
LENS = ["spot", "--lens", "AC254-100-A", "--epd", "12", "--fields", "0,2"]
FACILITY = ["spot", "--design", "{design}", "--objective", "25", "--fnum", "2.8"]
SEARCH = ["design-search", "--parts", "AC508-150-A", "--out", "{tmp}/found.toml"]
DESIGN = ["--relay-focal", "82.8", "--collimator-focal", "86.8"]
FEASIBILITY = ["feasibility", "--out", "{tmp}/map.npz"]
ENVELOPE = ["envelope", *DESIGN, "--out", "{tmp}/envelope.npz"]
TRUTH = ["sim", "truth", "--seed", "1", "--points", "{points}"]
DRIFT = ["drift", *CALIB, "--samples", "3"]
COMPENSATE = ["compensate", *CALIB]
CAMPAIGN = ["campaign", *CALIB, "--spec", "{spec}"]
RADIOMETRY = ["radiometry", *CALIB, "-o", "{tmp}/r.json"]
FLUXES = ["validate", *CALIB, "--mode", "radiometric", "--radiometry"]

# (argv, a word the message must hold); the cases first, then what fuzzing found
CASES = [
    # --seed -1 on every command that takes a seed
    (["bench", "selftest", "--seed", "-1"], "non-negative integer"),
    (["bench", "radiometer", "--wavelength", "-5"], "--wavelength"),
    (["bench", "radiometer", "--bench", "lab-example"], "has no power meter"),
    (["sim", "truth", "--seed", "-1", "--points", "{points}", "--out", "{tmp}/t.csv"], "seed"),
    (["calibrate", "--out", "{tmp}/c.json", "--seed", "-1"], "non-negative integer"),
    (["validate", *CALIB, "--seed", "-1"], "non-negative integer"),
    ([*DRIFT, "--interval-s", "60", "--seed", "-1"], "non-negative integer"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.png", "--seed", "-1"], "non-negative integer"),
    ([*CAMPAIGN, "--out", "{tmp}/run", "--seed", "-1"], "non-negative integer"),
    ([*RADIOMETRY, "--seed", "-1"], "non-negative integer"),
    (["radiometry", *CALIB, "-o", "{tmp}/r.npz"], "must end in .json"),
    (["radiometry", *CALIB, "-o", "{dir}"], "must end in .json"),
    (["radiometry", "--calibration", "{junk_json}", "-o", "{tmp}/r.json"], "JSON"),
    (["radiometry", "--calibration", "{missing}.json", "-o", "{tmp}/r.json"], "no such file"),
    ([*RADIOMETRY, "--bench", "nope"], "no bench profile named"),
    # --radiometry: junk, missing, another display's, a damaged map, where it has no use
    ([*FLUXES, "{junk_json}"], "JSON"),
    ([*FLUXES, "{missing}.json"], "no such file"),
    ([*FLUXES, "{radio_other}"], "display of 640 x 400 px"),
    ([*FLUXES, "{radio_damaged}"], "does not match"),
    (["validate", *CALIB, "--radiometry", "{radio}"], "is for --mode radiometric"),
    (["validate", *CALIB, "--mode", "radiometric", "--report", "{tmp}"], "geometric modes"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.png", "--radiometry", "{radio_other}"], "640 x 400"),
    ([*COMPENSATE, "{float_tif}", "{tmp}/o.tif", "--radiometry", "{radio}"], "one-channel"),
    (["calibrate", "--out", "{tmp}/c.json", "--seed", "1.5"], "seed"),
    (["calibrate", "--out", "{tmp}/c.json", "--seed", "abc"], "seed"),
    (["calibrate", "--out", "{tmp}/c.json", "--seed", str(2**70)], "2**63 - 1"),
    # sizes that do not fit in memory
    ([*FEASIBILITY, "--n", "200000"], "at most 1000"),
    ([*FEASIBILITY, "--n", "1"], "at least 2 samples"),
    ([*FEASIBILITY, "--fov-step", "1e-6"], "more than 1000 FoV samples"),
    ([*ENVELOPE, "--focal-n", "100000"], "at most 1000000"),
    ([*ENVELOPE, "--focal-n", "1000000"], "at most 500000"),
    ([*ENVELOPE, "--diag-n", "0"], "at least 2 samples"),
    ([*LENS, "--rings", "5000"], "1 to 50"),
    ([*FACILITY, "--rings", "5000"], "1 to 50"),
    ([*LENS, "--rings", "0"], "1 to 50"),
    # compensate: a junk TIFF, an output that is a directory, other images it cannot remap
    ([*COMPENSATE, "{junk_tif}", "{tmp}/o.png"], "not a readable TIFF"),
    ([*COMPENSATE, "{junk_png}", "{tmp}/o.png"], "not a readable image"),
    ([*COMPENSATE, "{scene}", "{dir}"], "must end in .png or .tif"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.jpg"], ".png or .tif"),
    ([*COMPENSATE, "{scene}", "{tmp}/o"], ".png or .tif"),
    ([*COMPENSATE, "{scene}", "/proc/x/o.png"], "nothing can be written"),
    ([*COMPENSATE, "{scene}", "{junk_json}/o.png"], "is a file, not a directory"),
    ([*COMPENSATE, "{missing}.png", "{tmp}/o.png"], "no such file"),
    ([*COMPENSATE, "{dir}", "{tmp}/o.png"], "not a file"),
    ([*COMPENSATE, "{small_png}", "{tmp}/o.png"], "display's resolution"),
    ([*COMPENSATE, "{stack_tif}", "{tmp}/o.png"], "display's resolution"),
    ([*COMPENSATE, "{int64_tif}", "{tmp}/o.tif"], "int64"),
    ([*COMPENSATE, "{float_tif}", "{tmp}/o.png"], "write a .tif"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.png", "--bench", "nope"], "no bench profile named"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.png", "--seed", "3"], "for the --bench"),
    ([*COMPENSATE, "{scene}", "{tmp}/o.png", "--allow-other-bench"], "for the --bench"),
    (["compensate", "--calibration", "{junk_json}", "{scene}", "{tmp}/o.png"], "JSON"),
    (["compensate", "--calibration", "", "{scene}", "{tmp}/o.png"], "file or directory name"),
    # design-search: objectives, f-number, evaluations, preference, scheduler, name, output
    ([*SEARCH, "--objectives", ""], "comma-separated numbers"),
    ([*SEARCH, "--objectives", ","], "comma-separated numbers"),
    ([*SEARCH, "--objectives", "-25"], "objective focal length"),
    ([*SEARCH, "--objectives", "25,nan"], "objective focal length"),
    ([*SEARCH, "--objectives", "0"], "objective focal length"),
    ([*SEARCH, "--objectives", "inf"], "objective focal length"),
    ([*SEARCH, "--fnum", "0"], "f-number"),
    ([*SEARCH, "--fnum", "nan"], "f-number"),
    ([*SEARCH, "--fnum", "1e308"], "f-number"),
    ([*SEARCH, "--max-nfev", "0"], "least-squares evaluations"),
    ([*SEARCH, "--max-nfev", "1.5"], "least-squares evaluations"),
    ([*SEARCH, "--shortlist", "0"], "shortlist"),
    ([*SEARCH, "--shortlist", "1000000000"], "1 to 100"),
    ([*SEARCH, "--refine", "-1"], "refined pairs"),
    ([*SEARCH, "--prefer-within", "nan"], "preference margin"),
    ([*SEARCH, "--prefer-within", "-1"], "preference margin"),
    ([*SEARCH, "--prefer-within", "-inf"], "--prefer-within=VALUE"),
    ([*SEARCH, "--prefer-within=-inf"], "preference margin"),
    ([*SEARCH, "--scheduler", "not-an-address"], "tcp://HOST:PORT"),
    ([*SEARCH, "--scheduler", "tcp://"], "tcp://HOST:PORT"),
    ([*SEARCH, "--scheduler", "tcp://host:99999"], "tcp://HOST:PORT"),
    ([*SEARCH, "--scheduler", "udp://host:8786"], "tcp://HOST:PORT"),
    ([*SEARCH, "--scheduler", "tcp://127.0.0.1:1"], "no Dask scheduler answers"),
    ([*SEARCH, "--name", "two\nlines"], "printable characters on one line"),
    ([*SEARCH, "--name", ""], "printable characters"),
    ([*SEARCH[:-1], "{tmp}/two\nlines.toml"], "give --name"),
    ([*SEARCH[:-1], "{tmp}/found"], "must end in .toml"),
    ([*SEARCH[:-1], "{tmp}/found.json"], "must end in .toml"),
    ([*SEARCH[:-1], "/proc/x/found.toml"], "nothing can be written"),
    ([*SEARCH[:-1], "{dir}"], "must end in .toml"),
    ([*SEARCH, "--fov-min", "nan"], "field of view"),
    ([*SEARCH, "--fov-min", "20", "--fov-max", "10"], "fov_min <= fov_max"),
    ([*SEARCH, "--relay-lenses", "0"], "1 <= N <= M <= 3"),
    ([*SEARCH, "--relay-lenses", "3-1"], "1 <= N <= M <= 3"),
    ([*SEARCH, "--collimator-lenses", "x"], "1 <= N <= M <= 3"),
    (["design-search", "--parts", ",", "--out", "{tmp}/found.toml"], "at least one catalogue"),
    (["design-search", "--parts", "nope", "--out", "{tmp}/found.toml"], "unknown lens 'nope'"),
    ([*SEARCH, "--lens-file", "{missing}"], "no such file"),
    ([*SEARCH, "--lens-file", "{junk_json}"], "lens catalogue"),
    # drift
    ([*DRIFT, "--interval-s", "nan"], "interval"),
    ([*DRIFT, "--interval-s", "0"], "interval"),
    ([*DRIFT, "--interval-s", "inf"], "interval"),
    ([*DRIFT, "--interval-s", "1e20"], "at most 604800"),
    ([*DRIFT[:-1], "2", "--interval-s", "60"], "at least 3 samples"),
    ([*DRIFT[:-1], "1000000000", "--interval-s", "60"], "3 to 10000"),
    ([*DRIFT, "--interval-s", "60", "--points", "49"], "at least 50 targets"),
    ([*DRIFT, "--interval-s", "60", "--points", "1000000000"], "50 to 100000"),
    ([*DRIFT, "--interval-s", "60", "--out", "{tmp}/drift.txt"], "must end in .json"),
    ([*DRIFT, "--interval-s", "60", "--out", "/proc/x/drift.json"], "nothing can be written"),
    ([*DRIFT, "--interval-s", "60", "--bench", "nope"], "no bench profile named"),
    (["drift", "--calibration", "{notemp}", "--samples", "3", "--interval-s", "60"], "temperature"),
    (["drift", "--calibration", "{missing}", "--samples", "3", "--interval-s", "60"], "no such"),
    # the silently accepted values of the issue
    ([*SEARCH, "--objectives", "25,-25"], "objective focal length"),
    ([*LENS[:4], "1000", *LENS[5:]], "wider than AC254-100-A's clear aperture"),
    ([*FEASIBILITY[:-1], "{tmp}/map"], "must end in .npz"),
    ([*ENVELOPE[:-1], "{tmp}/envelope"], "must end in .npz"),
    ([*FEASIBILITY, "--png", "{tmp}/map"], "must end in .png"),
    ([*FEASIBILITY, "--png", "{tmp}/map.jpg"], "must end in .png"),
    ([*FACILITY, "--png", "{tmp}/spot"], "must end in .png"),
    # calibrate: degree and outputs, before the acquisition
    (["calibrate", "--out", "{tmp}/c.json", "--degree", "0"], "polynomial degree"),
    (["calibrate", "--out", "{tmp}/c.json", "--degree", "8"], "from 1 to 7"),
    (["calibrate", "--out", "/proc/x/c.json"], "nothing can be written in /proc"),
    (["calibrate", "--out", "{dir}"], "must end in .json"),
    (["calibrate", "--out", "{tmp}/c"], "must end in .json"),
    (["calibrate", "--out", "/dev/null"], "must end in .json"),
    (["calibrate", "--out", "{junk_json}/c.json"], "is a file, not a directory"),
    (["calibrate", "--out", ""], "file or directory name"),
    (["calibrate", "--out", "{tmp}/c.json", "--report", "/proc/x/report"], "nothing can be"),
    (["calibrate", "--out", "{tmp}/c.json", "--report", "{junk_json}"], "not a directory"),
    (["calibrate", "--out", "{tmp}/c.json", "--session", "{junk_json}"], "not a directory"),
    (["calibrate", "--out", "{tmp}/c.json", "--intrinsics", "{missing}"], "no such file"),
    (["calibrate", "--out", "{tmp}/c.json", "--intrinsics", "{junk_json}"], "OpenCV"),
    (["calibrate", "--out", "{tmp}/c.json", "--bench", "nope"], "no bench profile named"),
    (["calibrate", "--out", "{tmp}/c.json", "--bench", "{junk_toml}"], "TOML"),
    (["calibrate", "--out", "{tmp}/c.json", "--model", "spline"], "invalid choice"),
    (["calibrate"], "required: --out"),
    (["calibrate", "--out", "{tmp}/c.json", "--model", "homography", "--degree", "3"], "--degree"),
    (["calibrate", "--out", "{tmp}/c.json", "--model", "homography", "--robust", "huber"], "not"),
    # validate
    (["validate", *CALIB, "--points", "5"], "at least 50 targets"),
    (["validate", *CALIB, "--points", "abc"], "number of targets"),
    (["validate", *CALIB, "--points", "1000000000"], "50 to 100000"),
    (["validate", *CALIB, "--session", "/proc/x/s"], "nothing can be written"),
    (["validate", *CALIB, "--report", "{junk_json}"], "not a directory"),
    (["validate", "--calibration", "{junk_tif}"], "JSON"),
    (["validate", "--calibration", "{dir}"], "not a file"),
    (["validate", *CALIB, "--mode", "best"], "invalid choice"),
    (["validate", *CALIB, "--save-frames"], "give --session DIR"),
    # campaign
    ([*CAMPAIGN, "--out", "{tmp}/run", "--health-ratio", "nan"], "health ratio"),
    ([*CAMPAIGN, "--out", "{tmp}/run", "--health-ratio", "0"], "health ratio"),
    ([*CAMPAIGN, "--out", "{tmp}/run", "--health-ratio", "2", "--no-health-check"], "skips"),
    ([*CAMPAIGN, "--out", "{junk_json}"], "not a directory"),
    ([*CAMPAIGN, "--out", "/proc/x/run"], "nothing can be written"),
    ([*CAMPAIGN, "--out", "{tmp}/run", "--bench", "nope"], "no bench profile named"),
    (["campaign", *CALIB, "--spec", "{junk_toml}", "--out", "{tmp}/run"], "TOML"),
    (["campaign", *CALIB, "--spec", "{missing}", "--out", "{tmp}/run"], "no such file"),
    (["campaign", "--calibration", "{dir}", "--spec", "{spec}", "--out", "{tmp}/r"], "not a file"),
    # bench and sim
    (["bench", "selftest", "--seed", "x"], "seed"),
    (["bench", "check", "--bench", "{junk_toml}"], "TOML"),
    (["bench", "check", "--bench", "{missing}.toml"], "no such file"),
    (["bench", "nope"], "invalid choice"),
    ([*TRUTH, "--out", "{tmp}/t.txt"], "must end in .csv"),
    ([*TRUTH, "--out", "/proc/x/t.csv"], "nothing can be written"),
    ([*TRUTH, "--out", "{tmp}/t.csv", "--bench", "lab-example"], "not a simulated bench"),
    (["sim", "truth", "--seed", "1", "--points", "{nan_csv}", "--out", "{tmp}/t.csv"], "finite"),
    (["sim", "truth", "--seed", "1", "--points", "{missing}", "--out", "{tmp}/t.csv"], "no such"),
    (
        ["sim", "truth", "--points", "{points}", "--out", "{tmp}/t.csv"],
        "--seed --nominal is required",
    ),
    (
        ["sim", "truth", "--seed", "1", "--nominal", *TRUTH[4:], "--out", "{tmp}/t.csv"],
        "not allowed",
    ),
    # doctor
    (["doctor", "--bench", "nope"], "no bench profile named 'nope'"),
    (["doctor", "--bench", ""], "no bench profile named ''"),
    (["doctor", "--bench", "{junk_toml}"], "TOML"),
    (["doctor", "--bench", "{missing}.toml"], "no such file"),
    (["doctor", "--bench", "{dir}"], "no such file"),
    (["doctor", "--seed", "1"], "unrecognized arguments: --seed 1"),
    (["doctor", "--json", "now"], "unrecognized arguments: now"),
    (["doctor", "--bench"], "expected one argument"),
    # spot
    ([*LENS[:4], "nan", *LENS[5:]], "entrance pupil diameter"),
    ([*LENS[:4], "0", *LENS[5:]], "entrance pupil diameter"),
    ([*LENS[:6], "95"], "field angle"),
    ([*LENS[:6], ""], "comma-separated numbers"),
    ([*LENS[:6], "nan"], "field angle"),
    ([*LENS, "--wavelengths", "0"], "wavelength"),
    ([*LENS, "--wavelengths", "a,b"], "wavelength"),
    ([*LENS, "--gaps", "5"], "give 0"),
    ([*LENS, "--gaps", "nan"], "air gap"),
    ([*LENS, "--objective", "25"], "facility spot"),
    ([*LENS, "--png", "{tmp}/s.png"], "facility spot"),
    (["spot", "--lens", ",", "--epd", "5", "--fields", "0"], "catalogue parts"),
    (["spot", "--lens", "AC254-100-A:X", "--epd", "5", "--fields", "0"], "orientation"),
    (["spot", "--lens", "AC254-100-A"], "--epd MM and --fields"),
    ([*LENS, "--lens-file", "{junk_tif}"], ".zmx, .zmf"),
    ([*FACILITY, "--objective", "-1"], "objective focal length"),
    ([*FACILITY, "--fnum", "0.1"], "0.5 to 100"),
    ([*FACILITY, "--epd", "5"], "lens-stack spot"),
    ([*FACILITY, "--focus", "paraxial", "--camera", "best"], "add --focus best"),
    ([*FACILITY, "--png", "/proc/x/s.png"], "nothing can be written"),
    (["spot", "--design", "{junk_toml}", "--objective", "25", "--fnum", "2.8"], "TOML"),
    (["spot", "--design", "{missing}", "--objective", "25", "--fnum", "2.8"], "no such file"),
    (["spot", "--design", "{design}"], "--objective MM and --fnum N"),
    (["spot", *LENS[1:], "--design", "{design}"], "either --lens"),
    # paraxial, feasibility, envelope
    (["paraxial", "--relay-focal", "nan", "--collimator-focal", "86.8", "--fov", "20"], "relay"),
    (["paraxial", *DESIGN, "--fov", "-inf"], "--fov=VALUE"),
    (["paraxial", *DESIGN, "--fov", "inf"], "between 0 and 180"),
    (["paraxial", *DESIGN, "--fov", "20", "--rail-max", "1e308"], "at most 100000 mm"),
    (["paraxial", *DESIGN, "--fov", "20", "--min-gap", "0"], "min_gap_mm"),
    (["paraxial", *DESIGN], "required: --fov"),
    (["paraxial", *DESIGN, "--fov", "20", "--nope"], "unrecognized arguments"),
    ([*FEASIBILITY, "--fr-max", "inf"], "relay focal length"),
    ([*FEASIBILITY, "--fr-min", "500"], "min < max"),
    ([*FEASIBILITY, "--fov-min", "30", "--fov-max", "10"], "fov_min"),
    ([*FEASIBILITY, "--fov-step", "0"], "FoV step"),
    ([*FEASIBILITY, "--design", ""], "--design takes FR,FC"),
    ([*FEASIBILITY, "--design", "nan,86.8"], "--design takes FR,FC"),
    ([*FEASIBILITY, "--design", "82.8,86.8,1"], "--design takes FR,FC"),
    ([*FEASIBILITY[:-1], "/proc/x/map.npz"], "nothing can be written"),
    ([*FEASIBILITY[:-1], "/sys/map.npz"], "nothing can be written"),
    ([*ENVELOPE, "--fnum", "nan"], "f-number"),
    ([*ENVELOPE, "--focal-min", "500"], "min < max"),
    ([*ENVELOPE, "--diag-max", "-1"], "sensor diagonal"),
    ([*ENVELOPE, "--png", "{dir}"], "must end in .png"),
    (["nope"], "invalid choice"),
    ([], "required: COMMAND"),
]


@pytest.fixture(scope="module")
def calibration_files(tmp_path_factory):
    """A calibration of a 1920x1200 display (recording its temperature) and one without it."""
    folder = tmp_path_factory.mktemp("calibration")
    axis = np.linspace(-0.1, 0.1, 12)
    los = np.column_stack([a.ravel() for a in np.meshgrid(axis, axis)])
    model, _ = fit_error_model(los, los * 1.01, degree=3)
    matrix = np.array([[7246.0, 0, 1023.5], [0, 7246.0, 767.5], [0, 0, 1.0]])
    camera = CameraIntrinsics(matrix, np.zeros(5), 2048, 1536)
    screen = ScreenCamera(1920, 1200, -5661.0)
    calib = Calibration(screen, camera, model, {"temperature_c": 22.0}).save(folder / "c.json")
    notemp = Calibration(screen, camera, model).save(folder / "notemp.json")
    dn = np.array([1.0, 16.0, 255.0])
    response = DisplayResponse(8, dn, (dn / 255) ** 2.15, np.zeros(3))
    emission = EmissionMap(100, 50, np.ones((20, 30), np.float32), np.zeros((20, 30), np.float32))
    camera_figures = CameraLinearity(64.0, 1.0, 0.0, 3800.0)
    radiometry = {}
    for name, size in (("radio", [1920, 1200]), ("radio_other", [640, 400]), ("damaged", None)):
        metadata = {"display_size": size or [1920, 1200]}
        stats = {"nominal_gamma": 2.2}
        measured = Radiometry(response, camera_figures, emission, metadata, stats)
        radiometry[name] = save_radiometry(folder / f"{name}.json", measured)
    for sidecar in folder.glob("damaged.emission.*.npz"):
        sidecar.write_bytes(sidecar.read_bytes()[:-1] + b"x")
    return {"calib": calib, "notemp": notemp, **radiometry, "radio_damaged": radiometry["damaged"]}


@pytest.fixture
def files(tmp_path, calibration_files):
    """Every file a case names, and {tmp}: an empty directory for the outputs."""
    inputs = tmp_path / "inputs"
    (inputs / "adir").mkdir(parents=True)
    for name in ("junk.tif", "junk.png", "junk.json"):
        (inputs / name).write_text("junk\n")
    (inputs / "junk.toml").write_text("= =\n")
    (inputs / "points.csv").write_text("x,y\n100,100\n")
    (inputs / "nan.csv").write_text("x,y\n1,nan\n")
    cv2.imwrite(str(inputs / "scene.png"), np.zeros((1200, 1920), np.uint8))
    cv2.imwrite(str(inputs / "small.png"), np.zeros((10, 10), np.uint8))
    tifffile.imwrite(inputs / "stack.tif", np.zeros((2, 1200, 1920), np.uint8))
    tifffile.imwrite(inputs / "int64.tif", np.zeros((1200, 1920), np.int64))
    tifffile.imwrite(inputs / "float.tif", np.zeros((1200, 1920), np.float32))
    shutil.copy(RESOURCES / "campaigns" / "stars-subpixel.toml", inputs / "spec.toml")
    (tmp_path / "out").mkdir()
    named = {
        "junk_tif": inputs / "junk.tif",
        "junk_png": inputs / "junk.png",
        "junk_json": inputs / "junk.json",
        "junk_toml": inputs / "junk.toml",
        "points": inputs / "points.csv",
        "nan_csv": inputs / "nan.csv",
        "scene": inputs / "scene.png",
        "small_png": inputs / "small.png",
        "stack_tif": inputs / "stack.tif",
        "int64_tif": inputs / "int64.tif",
        "float_tif": inputs / "float.tif",
        "spec": inputs / "spec.toml",
        "dir": inputs / "adir",
        "missing": inputs / "missing",
        "design": DESIGN_DIR / "first-design.toml",
        "tmp": tmp_path / "out",
        **calibration_files,
    }
    return {key: str(value) for key, value in named.items()}


@pytest.fixture
def started(monkeypatch):
    """The names of the devices and computations that started (each also fails the case)."""
    calls = []
    for module_name, names in TRIPWIRES.items():
        module = importlib.import_module(module_name)
        for name in names:

            def tripwire(*args, _name=name, **kwargs):
                calls.append(_name)
                raise AssertionError(f"{_name} ran before the bad argument was refused")

            monkeypatch.setattr(module, name, tripwire)
    return calls


def case_id(value) -> str:
    return " ".join(value) if isinstance(value, list) else value


@pytest.mark.parametrize(("argv", "words"), CASES, ids=case_id)
def test_a_bad_argument_exits_2_with_one_line_before_anything_starts(
    argv, words, files, started, capsys, monkeypatch
):
    monkeypatch.chdir(files["tmp"])
    argv = [arg.format(**files) for arg in argv]
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    command = " ".join(["retina", *(word for word in argv[:2] if word in COMMANDS)])
    assert lines[0].startswith(f"{command}: "), lines[0]
    assert words in lines[0], lines[0]
    assert started == []
    assert os.listdir(files["tmp"]) == []  # nothing written


@pytest.mark.parametrize(
    ("argv", "first"),
    [
        (["paraxial", *DESIGN, "--fov", "20"], "evaluate_design"),
        ([*FEASIBILITY, "--n", "8", "--png", "{tmp}/map.png"], "feasibility_map"),
        (ENVELOPE, "camera_envelope"),
        (LENS, "spot_diagram"),
        (FACILITY, "focus_facility"),
        ([*FACILITY, "--focus", "paraxial", "--png", "{tmp}/s.png"], "spot_table"),
        ([*SEARCH, "--name", 'a/b "c"'], "design_search"),
        (["calibrate", "--out", "{tmp}/c.json", "--seed", "0", "--degree", "7"], "load_bench"),
        (["validate", *CALIB, "--points", "50"], "load_bench"),
        ([*FLUXES, "{radio}", "--points", "50"], "load_bench"),
        ([*DRIFT, "--interval-s", "604800", "--out", "{tmp}/d.json"], "load_bench"),
        ([*COMPENSATE, "{scene}", "{dir}/inside.png"], "PixelicCompensator"),
        (
            [*COMPENSATE, "{scene}", "{tmp}/o.png", "--radiometry", "{radio}"],
            "RadiometricCompensator",
        ),
        ([*COMPENSATE, "{float_tif}", "{tmp}/o.tif", "--bench", "sim"], "load_bench"),
        ([*CAMPAIGN, "--out", "{tmp}/new/run", "--health-ratio", "1.5"], "load_bench"),
        (["bench", "selftest", "--seed", str(2**63 - 1)], "run_selftest"),
        (["doctor", "--bench", "lab-example", "--json"], "run_doctor"),
        ([*RADIOMETRY, "--no-emission", "--json"], "load_bench"),
        ([*TRUTH, "--out", "{tmp}/t.csv"], "load_bench"),
    ],
    ids=case_id,
)
def test_good_arguments_reach_the_tripwires(argv, first, files, started, monkeypatch):
    """The harness's control: good arguments do open the bench or start the computation."""
    monkeypatch.chdir(files["tmp"])
    with pytest.raises(AssertionError, match="ran before"):
        main([arg.format(**files) for arg in argv])
    assert started == [first]


@pytest.mark.parametrize(
    "argv",
    [
        [*SEARCH, "--scheduler", "not-an-address"],
        ["calibrate", "--bench", "lab-example", "--out", "/proc/x/c.json"],
        [*COMPENSATE, "{junk_tif}", "{tmp}/o.png", "--bench", "lab-example"],
    ],
    ids=["scheduler", "calibrate-headless", "compensate-junk-tiff"],
)
def test_a_bad_argument_is_one_line_in_a_headless_process(argv, files, tmp_path):
    """As a process without a display: no traceback, no abort from Qt, nothing written."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("QT_QPA_PLATFORM", None)
    env["HOME"], env["XDG_DATA_HOME"] = str(tmp_path), str(tmp_path / "data")
    code = "import sys; from retina_gui.cli import main; sys.exit(main(sys.argv[1:]))"
    result = subprocess.run(
        [sys.executable, "-c", code, *(arg.format(**files) for arg in argv)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.splitlines()) == 1 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"retina {argv[0]}: ")
    assert result.stdout == "" and os.listdir(files["tmp"]) == []


def test_help_still_prints_the_options(capsys):
    assert main(["design-search", "--help"]) == 0
    assert "--scheduler ADDRESS" in capsys.readouterr().out


def test_the_reported_output_is_the_written_file(files, capsys, monkeypatch):
    monkeypatch.chdir(files["tmp"])
    argv = ["feasibility", "--n", "8", "--out", "map.npz", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["out"] == "map.npz"
    assert os.listdir(files["tmp"]) == ["map.npz"]
