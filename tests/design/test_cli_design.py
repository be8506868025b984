"""`retina spot` and `retina design-search` through the dispatcher."""

import json

import numpy as np
import pytest

from retina_gui.cli import main
from retina_gui.core.design.facility import DESIGN_DIR, load_design


def run_json(capsys, argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_spot_lens_stack(capsys):
    out = run_json(capsys, ["spot", "--lens", "AC254-100-A", "--epd", "12", "--fields", "0,2,4"])
    assert out["efl_mm"] == pytest.approx(100.07, abs=0.01)
    assert len(out["rms_um"]) == 3 and len(out["rms_um"][0]) == 3
    assert out["distortion_pct"][0] == 0.0
    assert "transmitted" in out["rms_definition"] and "4 rings x 32 arms" in out["rms_definition"]
    # the d line alone: its own RMS, about its own centroid
    weighted = run_json(
        capsys,
        ["spot", "--lens", "AC254-100-A", "--epd", "12", "--fields", "0,2,4"]
        + ["--wavelength-weights", "0,1,0", "--rings", "6", "--arms", "24"],
    )
    d_line = [row[1] for row in weighted["rms_um"]]
    assert weighted["polychromatic_rms_um"] == pytest.approx(d_line, rel=1e-9)
    np.testing.assert_allclose(weighted["rms_um"], out["rms_um"], rtol=1e-3)  # converged
    best = run_json(
        capsys,
        [
            "spot",
            "--lens",
            "AC254-100-A,AC254-100-A:R",
            "--gaps",
            "5",
            "--epd",
            "10",
            "--fields",
            "0",
            "--focus",
            "best",
        ],
    )
    assert best["focus"] == "best" and best["efl_mm"] == pytest.approx(52.89, abs=0.01)


def test_spot_facility_table(capsys, tmp_path):
    png = tmp_path / "spot.png"
    out = run_json(
        capsys,
        [
            "spot",
            "--design",
            str(DESIGN_DIR / "first-design.toml"),
            "--objective",
            "25",
            "--fnum",
            "2.8",
            "--rings",
            "3",
            "--arms",
            "12",
            "--png",
            str(png),
        ],
    )
    assert [row["screen_mm"] for row in out["rows"]] == [0.0, 3.2, 6.4, 9.6]
    assert set(out["rows"][0]) >= {"screen_mm", "detector_mm", "field_deg", "rms_um"}
    assert "3 rings x 12 arms" in out["rms_definition"]
    assert png.exists()
    # a facility table focuses the screen stage unless told otherwise
    assert out["focus"] == "best" and out["screen_shift_mm"] != 0.0
    base = ["spot", "--design", str(DESIGN_DIR / "first-design.toml"), "--objective", "25"]
    paraxial = run_json(capsys, [*base, "--fnum", "2.8", "--rings", "3", "--focus", "paraxial"])
    assert paraxial["focus"] == "paraxial" and paraxial["screen_shift_mm"] == 0.0
    assert max(r["rms_um"] for r in paraxial["rows"]) > max(r["rms_um"] for r in out["rows"])


def test_spot_errors_are_clear(capsys):
    assert main(["spot", "--lens", "AC254-999-A", "--epd", "5", "--fields", "0"]) == 2
    assert "unknown lens 'AC254-999-A'" in capsys.readouterr().err
    assert main(["spot", "--design", "x.toml", "--lens", "AC254-100-A"]) == 2
    assert "either --lens" in capsys.readouterr().err
    argv = ["spot", "--lens", "AC254-100-A", "--epd", "5", "--fields", "0"]
    assert main([*argv, "--wavelength-weights", "1,1"]) == 2
    assert "one finite weight >= 0 per wavelength (3)" in capsys.readouterr().err


def test_spot_help_states_the_rms_definition(capsys):
    main(["spot", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "over the transmitted (unvignetted) area of the stop" in text
    assert "Gauss-Legendre in rho^2" in text


def test_design_search_command(capsys, tmp_path):
    out_file = tmp_path / "found.toml"
    argv = [
        "design-search",
        "--parts",
        "AC508-150-A",
        "--relay-lenses",
        "2",
        "--collimator-lenses",
        "2",
        "--shortlist",
        "3",
        "--refine",
        "0",
        "--prefer-within",
        "0",
        "--clear-aperture",  # AC508-150-A pairs vignette over 4-22 deg at their clear apertures
        "full",
        "--out",
        str(out_file),
        "--json",
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out_file.read_text().startswith("format_version = 1")
    assert load_design(out_file).name == "found"  # named after its file, not "retina-final"
    assert out["worst_rms_um"] > 0 and out["relay"]
    lines = captured.err.splitlines()
    assert lines[-1].startswith("design-search: 100 % (pairing 9/9")
    notes = load_design(out_file).notes
    assert notes["clear_aperture"] == "full"
    assert out["evaluated"] == notes["groups_screened"] + notes["pairs_traced"] == 6 + 9


# retina spot --lens AC254-100-A --epd 24 --fields 0,2 --json before clear apertures (the tracer
# has since changed its arithmetic: the same figures to 1e-9 relative, not to the last bit)
BEFORE_CLEAR_APERTURES = {
    "efl_mm": 100.06984064409458,
    "rms_um": [
        [8.194976375545604, 11.381479045981562, 7.179177421771167],
        [22.303816125617743, 25.290253653902166, 20.777826625326572],
    ],
    "polychromatic_rms_um": [9.096451533851663, 22.874280393285463],
    "vignetted_fraction": [0.0, 0.0],
}


def test_full_clear_aperture_reproduces_the_figures_before_clear_apertures(capsys):
    argv = ["spot", "--lens", "AC254-100-A", "--epd", "24", "--fields", "0,2"]
    full = run_json(capsys, [*argv, "--clear-aperture", "full"])
    for key, value in BEFORE_CLEAR_APERTURES.items():
        np.testing.assert_allclose(full[key], value, rtol=1e-9, atol=0, err_msg=key)
    assert full["clear_aperture"] == "full"
    assert main(argv) == 2  # wider than the 22.86 mm clear aperture
    assert "clear aperture (22.86 mm)" in capsys.readouterr().err
    base = ["spot", "--design", str(DESIGN_DIR / "first-design.toml"), "--objective", "25"]
    base += ["--fnum", "2.8", "--focus", "paraxial"]
    clear = run_json(capsys, base)
    lost = [row["vignetted_fraction"] for row in clear["rows"]]
    np.testing.assert_allclose(lost, [0, 0, 0, 0.1623], atol=1e-3)  # per field, area share
    full = run_json(capsys, [*base, "--clear-aperture", "full"])
    assert [row["vignetted_fraction"] for row in full["rows"]][3] == pytest.approx(
        0.05991910197388384, rel=1e-9
    )
