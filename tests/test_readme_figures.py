"""The README's measured figures are the program's: its marked blocks are what docs/figures.json
renders, and the JSON is what the simulated bench measures (seed 1 measured again here)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "docs" / "readme_figures.py")
readme_figures = importlib.util.module_from_spec(spec)
spec.loader.exec_module(readme_figures)
FIGURES = json.loads(readme_figures.FIGURES.read_text())


def test_the_readme_blocks_are_what_the_measured_figures_render():
    rendered = readme_figures.render(FIGURES)
    found = readme_figures.blocks(readme_figures.README.read_text())
    assert set(found) == set(rendered)
    for name, text in rendered.items():
        assert found[name] == text, f"README block {name!r}: run python docs/readme_figures.py"


def test_a_changed_figure_is_caught():
    changed = json.loads(json.dumps(FIGURES))
    changed["seeds"]["3"]["subpixel"]["p99_arcsec"] += 0.5
    found = readme_figures.blocks(readme_figures.README.read_text())
    assert readme_figures.render(changed)["sim-table"] != found["sim-table"]


@pytest.mark.slow
def test_the_figures_are_what_the_bench_measures():
    measured = readme_figures.measure_seed(1)
    recorded = FIGURES["seeds"]["1"]
    assert measured["points"] == recorded["points"] and measured["degree"] == recorded["degree"]
    assert measured["calibration_p99_arcsec"] == pytest.approx(
        recorded["calibration_p99_arcsec"], rel=0.02
    )
    for mode in readme_figures.MODES:
        for key in ("p50_arcsec", "p99_arcsec"):
            assert measured[mode][key] == pytest.approx(recorded[mode][key], rel=0.05), mode


@pytest.mark.slow
@pytest.mark.parametrize("label", ["`retina-final.toml`", "`retina-clear.toml`, `--camera best`"])
def test_the_design_table_is_what_the_tracer_gives(label):
    from retina_gui.core.design.catalog import load_catalog
    from retina_gui.core.design.facility import DESIGN_DIR, focus_facility, load_design, spot_table

    name, camera, criterion = readme_figures.DESIGN_ROWS[label]
    design = load_design(DESIGN_DIR / f"{name}.toml")
    model = focus_facility(
        design, 25.0, readme_figures.FNUM, load_catalog(), camera=camera, criterion=criterion
    )
    traced = [row["rms_um"] for row in spot_table(model)]
    recorded = FIGURES["designs"][label]["25"]
    assert traced == pytest.approx(recorded, rel=1e-6)
    assert (
        f"| {label} | {', '.join(f'{v:.1f}' for v in recorded)} |"
        in readme_figures.README.read_text()
    )
