"""Copies of the paraxial twin's profile (`sim-paraxial`, the paper's thin-lens facility) at a
chosen coverage margin: the paper's exact fill (its own, no margin) named explicitly, or the
mounting tolerance budget's worst case with the screen uncentred."""

from pathlib import Path

from hardware.config import resource_file


def _profile(folder: Path, name: str, margin: str) -> Path:
    text = resource_file("benches", "sim-paraxial").read_text(encoding="utf-8")
    text = text.replace("coverage_margin_mm = 0.0", f"coverage_margin_mm = {margin}")
    path = folder / f"{name}.toml"
    path.write_text(text.replace('name = "sim-paraxial"', f'name = "{name}"'), encoding="utf-8")
    return path


def exact_fill_profile(folder: Path) -> Path:
    """The exact-fill twin's profile (sim-paraxial's own, margin 0) written into `folder`."""
    return _profile(folder, "sim-exact-fill", "0.0")


def uncentred_profile(folder: Path) -> Path:
    """The twin whose relay keeps the tolerance budget's worst case (the screen uncentred) as
    margin, in `folder`."""
    return _profile(folder, "sim-budget", '"uncentred"')
