"""The README's measured figures of the simulated bench: measured here, written to
docs/figures.json and into the README's marked blocks, so the text and the program cannot part.

    python docs/readme_figures.py            # measure (about a minute), write both
    python docs/readme_figures.py --render   # rewrite the README from docs/figures.json only

A block is the text between `<!-- figures:NAME -->` and `<!-- /figures:NAME -->`;
tests/test_readme_figures.py fails when a block differs from what the JSON renders, and
re-measures seed 1 to check the JSON against the program.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import textwrap
from contextlib import closing
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures.json"
README = ROOT / "README.md"
KIND = "retina-readme-figures"
SEEDS = (1, 2, 3, 4, 5)
FACILITIES = ("sim-50mm", "sim-single-lens")
FACILITY_SEED = 3
CAMPAIGNS = ("stars-subpixel", "moon")
MOON_PHASES_DEG = (0.0, 30.0, 60.0, 90.0)
OBJECTIVES_MM, FNUM = (25.0, 50.0), 2.8
# README row -> (design file, camera placement, focus criterion), as `retina spot --design` takes
DESIGN_ROWS = {
    "`first-design.toml`": ("first-design", "vignetting", "sum"),
    "`retina-final.toml`": ("retina-final", "vignetting", "sum"),
    "`retina-final.toml`, `--camera best`": ("retina-final", "best", "sum"),
    "`retina-final.toml`, `--camera best --criterion worst`": ("retina-final", "best", "worst"),
    "`retina-clear.toml`, `--camera best`": ("retina-clear", "best", "sum"),
}
# the paper's own tables (section 4.3), quoted beside ours
PAPER_ROWS = {
    "paper, first solution": ((62.7, 50.6, 47.4, 128.3), (219.3, 224.3, 246.0, 298.9)),
    "paper, final design": ((10.4, 7.7, 5.0, 17.3), (12.0, 11.8, 12.6, 17.6)),
}
TARGETS = 2000  # validation targets per mode
MODES = ("pixelic", "subpixel", "downstream")
BLOCK = re.compile(
    r"(<!-- figures:(?P<name>[\w-]+) -->)(?P<body>.*?)(<!-- /figures:(?P=name) -->)", re.S
)


def aligned_bench(profile: str, seed: int):
    """The bench of `seed` as the alignment leaves it: its screen centred on the sensor when
    its profile has the screen mount's axes (retina_gui.core.centring)."""
    from hardware.base import CENTRING_ROLES
    from hardware.profile import load_bench
    from retina_gui.core.calibration.projection import screen_camera_for_bench
    from retina_gui.core.centring import centre_screen

    bench = load_bench(profile, seed=seed)
    if all(role in bench.stages for role in CENTRING_ROLES):
        centre_screen(bench, screen_camera_for_bench(bench))
    return bench


def measure_seed(seed: int, profile: str = "sim", modes: tuple[str, ...] = MODES) -> dict:
    """Calibrate the `profile` bench of `seed` and validate it in `modes` on never-seen targets."""
    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.compensation.validation import validate_bench

    with closing(aligned_bench(profile, seed)) as bench:
        calibration = calibrate_bench(bench, profile).calibration
        stats = calibration.statistics
        result = {
            "points": stats["points"],
            "degree": stats["degree"],
            "calibration_p99_arcsec": stats["residual_arcsec"]["p99"],
            "camera_ifov_arcsec": stats["camera_ifov_arcsec"],
            "screen_ifov_arcsec": stats["screen_ifov_arcsec"],
        }
        for mode in modes:
            errors = validate_bench(bench, calibration, mode, TARGETS).statistics["error_arcsec"]
            result[mode] = {"p50_arcsec": errors["p50"], "p99_arcsec": errors["p99"]}
    return result


def measure_other_bench(calibrated_seed: int, used_seed: int) -> dict:
    """A calibration of one simulated bench used, allowed, on another seed's bench."""
    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.compensation.validation import validate_bench

    with closing(aligned_bench("sim", calibrated_seed)) as bench:
        calibration = calibrate_bench(bench, "sim").calibration
    with closing(aligned_bench("sim", used_seed)) as other:
        run = validate_bench(other, calibration, "subpixel", TARGETS, allow_other_bench=True)
    errors = run.statistics["error_arcsec"]
    return {"calibrated_seed": calibrated_seed, "used_seed": used_seed, "p50_arcsec": errors["p50"]}


def measure_health(calibrated_seed: int, other_seed: int) -> dict:
    """The calibration health check of a calibration on its own bench and on another seed's."""
    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.compensation.health import check_health

    result = {"calibrated_seed": calibrated_seed, "other_seed": other_seed}
    with closing(aligned_bench("sim", calibrated_seed)) as bench:
        calibration = calibrate_bench(bench, "sim").calibration
        result["own"] = check_health(bench, calibration).as_dict()
    with closing(aligned_bench("sim", other_seed)) as other:
        result["other"] = check_health(other, calibration).as_dict()
    return result


def measure_preview(seed: int = 1) -> dict:
    """The compensation preview with its default scenes on the seed-`seed` bench: the star field
    in both point modes, and the default Moon at phases 0-90 deg."""
    import dataclasses

    import numpy as np

    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.hil.preview import MoonSettings, PreviewRequest, preview_scene

    result: dict = {"moon": {}}
    with closing(aligned_bench("sim", seed)) as bench:
        calibration = calibrate_bench(bench, "sim").calibration
        for mode in ("subpixel", "pixelic"):
            stats = preview_scene(bench, calibration, PreviewRequest("star field", mode))
            stats = stats.errors.statistics
            result[mode] = {
                "stars": stats["stars"],
                "p50_arcsec": stats["error_arcsec"]["p50"],
                "p99_arcsec": stats["error_arcsec"]["p99"],
            }
        for phase in MOON_PHASES_DEG:
            moon = dataclasses.replace(MoonSettings(), phase_angle_deg=phase)
            limb = preview_scene(bench, calibration, PreviewRequest("Moon", moon=moon)).errors
            result["moon"][f"{phase:g}"] = {
                "mean_offset_px": limb.statistics["mean_offset_px"],
                "p95_abs_offset_px": float(np.percentile(np.abs(limb.offset_px), 95)),
            }
    return result


def measure_designs() -> dict:
    """The spot table (RMS radii at the table's screen heights) of the bundled designs for each
    objective, with the screen focused and the camera placed as `retina spot --design` does."""
    from retina_gui.core.design.catalog import load_catalog
    from retina_gui.core.design.facility import DESIGN_DIR, focus_facility, load_design, spot_table

    catalog, rows = load_catalog(), {}
    for label, (name, camera, criterion) in DESIGN_ROWS.items():
        design = load_design(DESIGN_DIR / f"{name}.toml")
        rows[label] = {
            f"{objective:g}": [
                row["rms_um"]
                for row in spot_table(
                    focus_facility(
                        design, objective, FNUM, catalog, camera=camera, criterion=criterion
                    )
                )
            ]
            for objective in OBJECTIVES_MM
        }
    return rows


def measure_campaigns(seed: int = 1) -> dict:
    """The bundled star and Moon campaign specs run on the seed-`seed` bench with its own
    calibration: campaign-wide star errors (arcsec) and limb offsets (camera px)."""
    import tempfile

    from retina_gui.core.calibration.pipeline import calibrate_bench
    from retina_gui.core.hil.campaign import load_campaign_spec, run_campaign

    result = {}
    with closing(aligned_bench("sim", seed)) as bench, tempfile.TemporaryDirectory() as out:
        calibration = calibrate_bench(bench, "sim").calibration
        for name in CAMPAIGNS:
            spec = load_campaign_spec(ROOT / "resources" / "campaigns" / f"{name}.toml")
            summary = run_campaign(bench, calibration, spec, Path(out) / name)
            result[name] = {
                "frames": summary.frames,
                "errors_arcsec": summary.errors_arcsec,
                "errors_px": summary.errors_px,
            }
    return result


def measure() -> dict:
    seeds = {}
    for seed in SEEDS:
        print(f"seed {seed}…", file=sys.stderr, flush=True)
        seeds[str(seed)] = measure_seed(seed)
    print("other facilities…", file=sys.stderr, flush=True)
    facilities = {
        profile: measure_seed(FACILITY_SEED, profile, ("subpixel",)) for profile in FACILITIES
    }
    return {
        "kind": KIND,
        "format_version": 1,
        "targets": TARGETS,
        "seeds": seeds,
        "facilities": facilities,
        "other_bench": measure_other_bench(1, 2),
        "campaigns": measure_campaigns(),
        "health": measure_health(3, 7),
        "preview": measure_preview(),
        "designs": measure_designs(),
    }


def _span(values: list[float], unit: str = '"') -> str:
    low, high = min(values), max(values)
    return f"{low:.1f}{unit}" if f"{low:.1f}" == f"{high:.1f}" else f"{low:.1f}-{high:.1f}{unit}"


def render(figures: dict) -> dict[str, str]:
    """The README blocks, by name, from the measured figures."""
    seeds = figures["seeds"]
    rows = [
        f'| {seed} | {s["calibration_p99_arcsec"]:.2f}" ({s["points"]}) | '
        f'{s["pixelic"]["p50_arcsec"]:.1f}" / {s["pixelic"]["p99_arcsec"]:.1f}" | '
        f'{s["subpixel"]["p50_arcsec"]:.2f}" / {s["subpixel"]["p99_arcsec"]:.2f}" |'
        for seed, s in seeds.items()
    ]
    camera_ifov = _span([s["camera_ifov_arcsec"] for s in seeds.values()])
    screen_ifov = _span([s["screen_ifov_arcsec"] for s in seeds.values()])
    calibration = [s["calibration_p99_arcsec"] for s in seeds.values()]
    subpixel = [s["subpixel"]["p99_arcsec"] for s in seeds.values()]
    downstream = [s["downstream"]["p99_arcsec"] for s in seeds.values()]
    first = seeds["1"]
    heading = (
        f"On the simulated `sim` bench (25 mm camera, camera IFoV {camera_ifov}, screen IFoV "
        f"{screen_ifov}, {figures['targets']} validation targets per mode):"
    )
    table = "\n".join(
        [
            textwrap.fill(heading, 100),
            "",
            "| seed | calibration p99 (dots) | pixelic p50 / p99 | sub-pixel p50 / p99 |",
            "|---|---|---|---|",
            *rows,
            "",
            f"Downstream correction reaches {_span(downstream)} p99.",
        ]
    )
    fifty, single = (figures["facilities"][name] for name in FACILITIES)
    other = figures["other_bench"]
    stars, moon = (figures["campaigns"][name] for name in CAMPAIGNS)
    health = figures["health"]
    preview = figures["preview"]
    sub, pix = preview["subpixel"], preview["pixelic"]
    means = [abs(m["mean_offset_px"]) for m in preview["moon"].values()]
    p95s = [m["p95_abs_offset_px"] for m in preview["moon"].values()]
    own, other_health = health["own"], health["other"]

    def spots(values) -> str:
        return ", ".join(f"{v:.1f}" for v in values)

    designs = figures["designs"]
    measured = {
        label: tuple(designs[label][f"{f:g}"] for f in OBJECTIVES_MM) for label in DESIGN_ROWS
    }
    order = [
        "paper, first solution",
        "`first-design.toml`",
        "paper, final design",
        *list(DESIGN_ROWS)[1:],
    ]
    every = {**PAPER_ROWS, **measured}
    design_table = "\n".join(
        [
            "| design | 25 mm objective (um) | 50 mm objective (um) |",
            "|---|---|---|",
            *(
                f"| {label} | {spots(every[label][0])} | {spots(every[label][1])} |"
                for label in order
            ),
        ]
    )
    return {
        "design-table": f"\n{design_table}\n",
        "preview-stars": (
            f"On seed 1, 300 stars of magnitude 2-6 ({sub['stars']} in view): sub-pixel p50 "
            f"{sub['p50_arcsec']:.1f}″, p99 {sub['p99_arcsec']:.1f}″; pixelic p50 "
            f"{pix['p50_arcsec']:.0f}″, p99 {pix['p99_arcsec']:.0f}″"
        ),
        "preview-moon": (
            f"a compensated 0.8° Moon lands within ±{max(means):.2f} camera px on average at "
            f"phases 0-90° (p95 {min(p95s):.2f}-{max(p95s):.2f} px)"
        ),
        "health": (
            f"On the sim bench it passes at "
            f'{own["p99_arcsec"]:.1f}" (limit {own["limit_arcsec"]:.1f}") for a seed-'
            f"{health['calibrated_seed']} calibration on its own bench, and fails at "
            f'{other_health["p99_arcsec"]:.0f}" on the seed-{health["other_seed"]} bench'
        ),
        "campaigns": (
            f"On the sim bench (seed 1), {stars['frames']} sub-pixel star frames give p99 "
            f"{stars['errors_arcsec']['p99']:.1f} arcsec; {moon['frames']} Moon frames give limb "
            f"offsets p95 {moon['errors_px']['p95']:.2f} camera px"
        ),
        "sim-table": f"\n{table}\n",
        "other-benches": (
            f"a calibration from seed {other['calibrated_seed']} used on seed "
            f"{other['used_seed']}'s bench errs by ~{other['p50_arcsec']:.0f}\" (p50). The other "
            f"facilities work the same way: `sim-50mm` (camera IFoV "
            f'{fifty["camera_ifov_arcsec"]:.1f}") calibrates to '
            f'{fifty["calibration_p99_arcsec"]:.2f}" p99 and `sim-single-lens` (screen upright) '
            f'to {single["calibration_p99_arcsec"]:.2f}" p99, sub-pixel compensation '
            f'{fifty["subpixel"]["p99_arcsec"]:.2f}" and {single["subpixel"]["p99_arcsec"]:.2f}" '
            f"p99 (seed {FACILITY_SEED})"
        ),
        "sim-range": (
            f"On seeds 1-5 the calibration residual p99 is {_span(calibration, ' arcsec')} and "
            f"the sub-pixel compensation p99 {_span(subpixel, ' arcsec')}"
        ),
        "wizard-seed1": (
            f"{first['points']} points, degree {first['degree']} chosen by held-out error, "
            f"residual p99 {first['calibration_p99_arcsec']:.2f}″"
        ),
    }


def blocks(text: str) -> dict[str, str]:
    """The README's marked blocks, by name."""
    return {m.group("name"): m.group("body") for m in BLOCK.finditer(text)}


def rewrite(text: str, rendered: dict[str, str]) -> str:
    missing = set(rendered) - set(blocks(text))
    if missing:
        raise SystemExit(f"README.md has no block {', '.join(sorted(missing))}: add the markers")
    return BLOCK.sub(lambda m: m.group(1) + rendered[m.group("name")] + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--render", action="store_true", help="only rewrite the README")
    args = parser.parse_args(argv)
    if args.render:
        figures = json.loads(FIGURES.read_text())
    else:
        figures = measure()
        FIGURES.write_text(json.dumps(figures, indent=1) + "\n")
    README.write_text(rewrite(README.read_text(), render(figures)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
