"""A synthetic facility for unit tests: rotation, scale, shift and distortion of screen LoSes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.base import CameraIntrinsics
from hardware.config import RESOURCES


def drifting_sim_profile(directory: Path) -> Path:
    """The `sim` profile with a 1.5 deg C daily temperature cycle and a manual clock."""
    profile = (RESOURCES / "benches" / "sim.toml").read_text()
    profile = profile.replace(
        "celsius = 22.0\n", "celsius = 22.0\ndrift_amplitude_c = 1.5\ndrift_period_s = 86400.0\n"
    ).replace('clock = "realtime"', 'clock = "manual"')
    path = directory / "sim-drift.toml"
    path.write_text(profile)
    return path


@dataclass(frozen=True)
class SyntheticFacility:
    """l_f,d = s R(theta) l + t + radial k1 r^2 l + tangential (p1, p2), a smooth warp of LoSes."""

    rotation_deg: float = 0.3
    scale: float = 1.01
    shift: tuple[float, float] = (2e-4, -1e-4)
    k1: float = 0.02
    p1: float = 1e-4
    p2: float = -2e-4

    def forward(self, los: np.ndarray) -> np.ndarray:
        theta = np.radians(self.rotation_deg)
        rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        x, y = los[:, 0], los[:, 1]
        r2 = x**2 + y**2
        dx = 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x**2)
        dy = self.p1 * (r2 + 2 * y**2) + 2 * self.p2 * x * y
        warped = los * (1 + self.k1 * r2)[:, None] + np.column_stack([dx, dy])
        return self.scale * warped @ rotation.T + np.asarray(self.shift)


def camera_25mm() -> CameraIntrinsics:
    """The 25 mm objective on a 2048x1536, 3.45 um sensor, with a mild distortion."""
    f_px = 25 / 3.45e-3
    matrix = np.array([[f_px, 0, 1023.5], [0, f_px, 767.5], [0, 0, 1.0]])
    return CameraIntrinsics(matrix, np.array([-0.05, 0.02, 1e-4, -1e-4, 0.0]), 2048, 1536)


def grid_los(n: int = 40, half_extent: float = 0.1) -> np.ndarray:
    """A square grid of LoSes covering +-half_extent on both axes."""
    axis = np.linspace(-half_extent, half_extent, n)
    x, y = np.meshgrid(axis, axis)
    return np.column_stack([x.ravel(), y.ravel()])


def render_spots(
    xy: np.ndarray,
    flux: np.ndarray | float,
    shape: tuple[int, int],
    sigma_px: float = 1.5,
    background: float = 100.0,
    read_noise: float = 3.0,
    seed: int = 0,
    saturation: float | None = None,
) -> np.ndarray:
    """A float frame of pixel-integrated Gaussian spots on a flat noisy background."""
    from scipy.special import erf

    radius = int(np.ceil(5 * sigma_px)) + 1
    flux = np.broadcast_to(np.asarray(flux, dtype=float), (len(xy),))
    base = np.rint(xy).astype(int)
    offsets = np.arange(-radius, radius + 1)

    def integrated(centre: np.ndarray, pixel: np.ndarray) -> np.ndarray:
        scale = np.sqrt(2) * sigma_px
        return 0.5 * (erf((pixel + 0.5 - centre) / scale) - erf((pixel - 0.5 - centre) / scale))

    px = base[:, 0, None] + offsets[None, :]
    py = base[:, 1, None] + offsets[None, :]
    wx = integrated(xy[:, 0, None], px)
    wy = integrated(xy[:, 1, None], py)
    patches = flux[:, None, None] * wy[:, :, None] * wx[:, None, :]
    rows = np.broadcast_to(py[:, :, None], patches.shape)
    cols = np.broadcast_to(px[:, None, :], patches.shape)
    inside = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    frame = np.zeros(shape)
    np.add.at(frame, (rows[inside], cols[inside]), patches[inside])
    rng = np.random.default_rng(seed)
    frame += background + rng.normal(0, read_noise, shape)
    if saturation is not None:
        frame = np.minimum(frame, saturation)
    return frame
