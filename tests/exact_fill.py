"""A copy of the `sim` profile whose relay is sized to the paper's exact fill (no margin)."""

from pathlib import Path

from hardware.config import resource_file

PRESET = 'camera_preset = "cam-25mm"'


def exact_fill_profile(folder: Path) -> Path:
    """Write the exact-fill twin's profile into `folder` and return its path."""
    text = resource_file("benches", "sim").read_text(encoding="utf-8")
    text = text.replace(PRESET, f"{PRESET}\ncoverage_margin_mm = 0.0")
    path = folder / "sim-exact-fill.toml"
    path.write_text(text.replace('name = "sim"', 'name = "sim-exact-fill"'), encoding="utf-8")
    return path
