"""Camera presets (resources/cameras/*.toml): optics, sensor, intrinsics, noise and spot size."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.base import CameraIntrinsics, CameraOptics, ProfileError
from hardware.config import Section, non_negative, pixels, positive, read_toml, resource_file


@dataclass(frozen=True)
class SensorNoise:
    """Sensor radiometry: electrons to DN and the noise floor."""

    full_well_e: float
    read_noise_e: float
    dark_level_dn: float
    conversion_gain_dn_per_e: float  # at 0 dB


@dataclass(frozen=True)
class CameraPreset(CameraOptics):
    """A camera preset: its optics (CameraOptics) plus sensor, intrinsics, noise and spot size."""

    name: str
    bit_depth: int
    intrinsics: CameraIntrinsics
    noise: SensorNoise
    exposure_range_us: tuple[float, float]
    gain_range_db: tuple[float, float]
    spot_field_mm: tuple[float, ...]  # detector radius of each tabulated spot
    spot_rms_radius_um: tuple[float, ...]  # RMS spot radius of the facility + objective


def load_camera_preset(name_or_path: str) -> CameraPreset:
    """Read resources/cameras/<name>.toml (or a path); ProfileError names the key at fault."""
    path = resource_file("cameras", name_or_path)
    root = Section(path, "", read_toml(path, "camera preset"))
    width = root.get("width", int, check=pixels)
    height = root.get("height", int, check=pixels)
    bit_depth = root.get("bit_depth", int, check=lambda v: None if 8 <= v <= 16 else "8..16")
    intr = root.table("intrinsics")
    fx, fy = intr.get("fx", float, check=positive), intr.get("fy", float, check=positive)
    cx = intr.get("cx", float, check=lambda v: None if 0 <= v <= width else "must be on the image")
    cy = intr.get("cy", float, check=lambda v: None if 0 <= v <= height else "must be on the image")
    dist = intr.floats("dist", 5)
    intr.done()
    noise_t = root.table("noise")
    noise = SensorNoise(
        full_well_e=noise_t.get("full_well_e", float, check=positive),
        read_noise_e=noise_t.get("read_noise_e", float, check=non_negative),
        dark_level_dn=noise_t.get(
            "dark_level_dn",
            float,
            check=lambda v: None if 0 <= v < 2**bit_depth else f"must be in [0, 2**{bit_depth})",
        ),
        conversion_gain_dn_per_e=noise_t.get("conversion_gain_dn_per_e", float, check=positive),
    )
    noise_t.done()
    spot = root.table("spot")
    field_mm = spot.floats("field_mm")
    rms_um = spot.floats("rms_radius_um")
    spot.done()
    if (
        len(field_mm) != len(rms_um)
        or len(field_mm) < 2
        or np.any(np.diff(field_mm) <= 0)
        or field_mm[0] < 0
        or min(rms_um) <= 0
    ):
        raise ProfileError(
            f"{path}: [spot] field_mm and rms_radius_um must be lists of the same length (>= 2) "
            "with field_mm increasing from >= 0 and every radius > 0"
        )
    preset = CameraPreset(
        name=root.get("name", str),
        focal_length_mm=root.get("focal_length_mm", float, check=positive),
        f_number=root.get("f_number", float, check=positive),
        width=width,
        height=height,
        pixel_pitch_mm=root.get("pixel_pitch_mm", float, check=positive),
        bit_depth=bit_depth,
        intrinsics=CameraIntrinsics(
            camera_matrix=np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
            dist_coeffs=np.array(dist),
            width=width,
            height=height,
        ),
        noise=noise,
        exposure_range_us=_range(root, "exposure_range_us"),
        gain_range_db=_range(root, "gain_range_db"),
        spot_field_mm=field_mm,
        spot_rms_radius_um=rms_um,
    )
    root.done()
    return preset


def _range(section: Section, key: str) -> tuple[float, float]:
    low, high = section.floats(key, 2)
    if not low <= high or key.startswith("exposure") and not low > 0:
        raise ProfileError(
            f"{section.path}: {key} must be [low, high] with low <= high (exposures > 0), got "
            f"[{low:g}, {high:g}]"
        )
    return low, high
