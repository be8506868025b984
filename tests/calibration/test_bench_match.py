"""A calibration is bound to its bench: refused on another camera or display, warned about on
another simulated seed, profile or stage positions, and a simulated bench is one bench."""

import dataclasses
import json

import pytest

from hardware.config import resource_file
from hardware.profile import load_bench
from hardware.sim import truth
from hardware.sim.builder import DEFAULT_SEED
from retina_gui.cli import main
from retina_gui.core.calibration.bench_match import (
    STAGE_TOLERANCE_MM,
    OtherBenchError,
    check_calibration_bench,
)
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.compensation.validation import validate_bench

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def calibration():
    """A calibration of the default simulated bench (no seed given, as the GUI opens it)."""
    bench = load_bench("sim")
    try:
        return calibrate_bench(bench, "sim").calibration
    finally:
        bench.close()


@pytest.fixture
def open_bench():
    opened = []

    def open_(profile="sim", seed=None):
        opened.append(load_bench(profile, seed=seed))
        return opened[-1]

    yield open_
    for bench in opened:
        bench.close()


def test_a_simulated_bench_opened_without_a_seed_is_the_same_bench_every_time(open_bench):
    first, again = open_bench(), open_bench()
    assert first.settings["seed"] == again.settings["seed"] == DEFAULT_SEED
    assert truth.hidden_errors(first) == truth.hidden_errors(again)
    assert truth.hidden_errors(open_bench(seed=DEFAULT_SEED + 1)) != truth.hidden_errors(first)


def test_the_profile_can_name_its_seed_and_an_explicit_seed_wins(open_bench, tmp_path):
    text = resource_file("benches", "sim").read_text()
    profile = tmp_path / "seeded.toml"
    profile.write_text(text.replace("[sim]", "[sim]\nseed = 7", 1))
    assert "[sim]" in text
    assert open_bench(str(profile)).settings["seed"] == 7
    assert open_bench(str(profile), seed=3).settings["seed"] == 3


def test_the_calibration_records_its_bench(calibration):
    metadata = calibration.metadata
    assert metadata["seed"] == DEFAULT_SEED and metadata["simulated"] is True
    assert metadata["camera"] == "simulated cam-25mm" and metadata["camera_size"] == [2048, 1536]
    assert metadata["display_size"] == [1920, 1200] and metadata["bench_name"] == "sim"


def test_its_own_bench_gives_no_warning(calibration, open_bench):
    assert check_calibration_bench(calibration, open_bench()) == []


def test_another_seed_is_warned_about(calibration, open_bench):
    (warning,) = check_calibration_bench(calibration, open_bench(seed=DEFAULT_SEED + 4))
    assert f"simulated bench seed {DEFAULT_SEED} then, {DEFAULT_SEED + 4} now" in warning


def test_another_camera_is_refused_unless_allowed(calibration, open_bench):
    bench = open_bench("sim-50mm")
    with pytest.raises(OtherBenchError, match="camera 'simulated cam-25mm' then.*allow"):
        check_calibration_bench(calibration, bench)
    (warning,) = check_calibration_bench(calibration, bench, allow_other_bench=True)
    assert "simulated cam-50mm" in warning and "bench 'sim' then, 'sim-50mm' now" in warning


def test_another_resolution_is_refused_even_when_allowed(calibration, open_bench):
    smaller = dataclasses.replace(
        calibration, screen=dataclasses.replace(calibration.screen, width=1280)
    )
    with pytest.raises(OtherBenchError, match="display 1280x1200 then, 1920x1200 now"):
        check_calibration_bench(smaller, open_bench(), allow_other_bench=True)


def test_a_stage_moved_since_the_calibration_is_warned_about(calibration, open_bench):
    bench = open_bench()
    relay = bench.stages["relay"]
    relay.move_to(relay.position_mm + 4 * STAGE_TOLERANCE_MM)
    relay.wait()
    (warning,) = check_calibration_bench(calibration, bench)
    assert "relay stage at" in warning
    assert check_calibration_bench(calibration, bench, read_stages=False) == []


def test_validation_refuses_another_camera_and_carries_the_warnings(calibration, open_bench):
    with pytest.raises(OtherBenchError):
        validate_bench(open_bench("sim-50mm"), calibration, n_points=60)
    run = validate_bench(open_bench(seed=DEFAULT_SEED + 4), calibration, n_points=60)
    assert len(run.warnings) == 1 and run.statistics["error_arcsec"]["p50"] > 100


def test_cli_validate_exits_2_on_another_camera_and_warns_when_allowed(
    calibration, tmp_path, capsys
):
    path = calibration.save(tmp_path / "calib.json")
    argv = ["validate", "--bench", "sim-50mm", "--calibration", str(path), "--points", "60"]
    assert main([*argv, "--json"]) == 2
    err = capsys.readouterr().err
    assert "retina validate: the calibration was made on another bench" in err
    assert "--allow-other-bench" in err
    assert main([*argv, "--json", "--allow-other-bench"]) == 0
    out, err = capsys.readouterr()
    assert "retina validate: warning: the calibration was taken on another bench" in err
    assert json.loads(out)["warnings"] and "simulated cam-50mm" in json.loads(out)["warnings"][0]
