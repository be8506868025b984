"""Campaign specs: a TOML file saying which scenes to feed the facility and how (paper section 6).

    format_version = 1
    kind = "stars"             # or "moon", or "sky" (catalogue stars at known attitudes)
    frames = 20
    seed = 7                   # frame k's scene is drawn from (seed, k) alone
    compensation = "subpixel"  # stars: "subpixel" or "pixelic"; the Moon is always remapped
    exposure_us = "auto"       # or a number: "auto" exposes once, on the first frame
    settle_s = 0.05            # show -> grab; omitted: the bench's ([display] settle_ms)
    [stars]                    # n_stars, magnitudes, count_slope, min_separation_px, psf_sigma_px
    [moon]                     # [low, high] ranges each frame's Moon is drawn from, and shading
    [sky]                      # catalogue, magnitude_limit, epoch, zero_point_e_per_s, ...
    [attitudes]                # source = "random", "file" (with file) or "slew" (start, rate)

Files a spec names (a user catalogue, an attitude file) are relative to the spec's directory.

Every problem is a RetinaError naming the file, the key and the fix.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hardware.config import parse_toml
from hardware.display_base import MIN_BRIGHTNESS
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.scenes import SHADINGS
from retina_gui.core.hil.stars import POINT_MODES

FORMAT_VERSION = 1
KINDS = ("stars", "moon", "sky")
KIND_TABLES_OF = {"stars": ("stars",), "moon": ("moon",), "sky": ("sky", "attitudes")}
KIND_TABLES = ("stars", "moon", "sky", "attitudes")
ATTITUDE_SOURCES = ("random", "file", "slew")
_MISSING = object()


@dataclass(frozen=True)
class StarSettings:
    """The star field of every frame (scenes.star_field) and its PSF on the display."""

    n_stars: int = 300
    magnitudes: tuple[float, float] = (2.0, 6.0)  # (bright, faint)
    count_slope: float = 0.0
    min_separation_px: float = 20.0
    psf_sigma_px: float = 0.0


@dataclass(frozen=True)
class MoonSettings:
    """Ranges (low, high) each frame's Moon is drawn from, uniformly; the offset of its centre
    from the screen centre (screen px) in a uniformly drawn direction."""

    angular_radius_deg: tuple[float, float] = (0.6, 1.0)
    phase_deg: tuple[float, float] = (0.0, 60.0)
    sun_angle_deg: tuple[float, float] = (-180.0, 180.0)
    centre_offset_px: tuple[float, float] = (0.0, 40.0)
    shading: str = "lambert"


@dataclass(frozen=True)
class SkySettings:
    """The catalogue stars of a sky campaign and the flux they give at the camera (section 6.1).

    zero_point_e_per_s None: computed from the camera's pupil (V band, quantum efficiency qe),
    unless zero_point_w_m2 gives a magnitude-0 star's irradiance at the pupil (V band: 3.19e-9),
    which the bench's power meter turns into display flux (hil.pupil_irradiance).
    """

    catalogue: str = "hipparcos"  # or a CSV file: id, ra_deg, dec_deg, magnitude
    magnitude_limit: float = 6.5
    epoch: float = 2026.0
    zero_point_e_per_s: float | None = None
    zero_point_w_m2: float | None = None
    qe: float = 0.6
    double_separation_px: float = 2.0  # closer pairs are one spot: reported, not scored
    # the display's luminance setting (of full); None: the level putting the brightest star at
    # one pixel's full scale, where the display has a brightness control
    display_brightness: float | None = None


@dataclass(frozen=True)
class AttitudeSettings:
    """Where each frame's attitude (ICRS -> camera) comes from (hil.sky.attitudes)."""

    source: str = "random"  # uniform on SO(3) from (seed, frame)
    file: str = ""  # source "file": q_x,q_y,q_z,q_w or ra_deg,dec_deg,roll_deg per frame
    start_ra_dec_roll_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # source "slew"
    rate_deg_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # body rate, camera axes
    interval_s: float = 1.0  # between frames of a slew
    substeps: int = 8  # positions along each star's track over the exposure


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec; exposure_us None: auto-expose on the first frame."""

    kind: str
    frames: int
    seed: int = 0
    compensation: str = "subpixel"
    exposure_us: float | None = None
    settle_s: float | None = None  # None: the bench's settle time (Bench.settle_time)
    stars: StarSettings = StarSettings()
    moon: MoonSettings = MoonSettings()
    sky: SkySettings = SkySettings()
    attitudes: AttitudeSettings = AttitudeSettings()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the manifest compares it on resume)."""
        data = dataclasses.asdict(self)
        data["exposure_us"] = "auto" if self.exposure_us is None else self.exposure_us
        for table in KIND_TABLES:
            if table not in KIND_TABLES_OF[self.kind]:
                data.pop(table)
        if self.kind == "sky" and self.sky.zero_point_e_per_s is None:
            data["sky"]["zero_point_e_per_s"] = "camera"
        if self.kind == "sky" and self.sky.zero_point_w_m2 is None:
            data["sky"].pop("zero_point_w_m2")  # a manifest from before the key reads the same
        if self.kind == "sky" and self.sky.display_brightness is None:
            data["sky"]["display_brightness"] = "auto"
        return {"format_version": FORMAT_VERSION, **_lists(data)}


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _lists(item) for key, item in value.items()}
    if isinstance(value, tuple):
        return list(value)
    return value


class _Table:
    """One TOML table being read: typed, range-checked look-ups and a check for unknown keys."""

    def __init__(self, path: Path, where: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise RetinaError(f"{path}: [{where}] must be a table; write it as [{where}]")
        self.path, self.where, self.data, self.used = path, where, data, set()

    def fail(self, key: str, problem: str) -> RetinaError:
        name = f"{self.where}.{key}" if self.where else key
        return RetinaError(f"{self.path}: {name}: {problem}")

    def get(self, key: str, default: Any = _MISSING) -> Any:
        self.used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.fail(key, "missing; add it to the spec")
        return default

    def number(
        self, key: str, default: Any, low: float, high: float = math.inf, integer: bool = False
    ) -> float:
        value = self.get(key, default)
        kind = "an integer" if integer else "a number"
        wrong = isinstance(value, bool) or not isinstance(value, int if integer else (int, float))
        wrong = wrong or not integer and isinstance(value, int) and abs(value) >= 2**1024
        if wrong or isinstance(value, float) and math.isnan(value) or not low <= value <= high:
            limit = f">= {low:g}" if high == math.inf else f"in [{low:g}, {high:g}]"
            raise self.fail(key, f"must be {kind} {limit}, got {value!r}; correct the value")
        return value if integer else float(value)

    def choice(self, key: str, options: tuple[str, ...], default: Any = _MISSING) -> str:
        value = self.get(key, default)
        if value not in options:
            choices = " or ".join(repr(option) for option in options)
            raise self.fail(key, f"must be {choices}, got {value!r}")
        return value

    def range(self, key: str, default: tuple, low: float, high: float) -> tuple[float, float]:
        value = self.get(key, default)
        ok = isinstance(value, (list, tuple)) and len(value) == 2
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if not ok or not low <= value[0] <= value[1] <= high:  # NaN and huge integers fail here
            raise self.fail(
                key,
                f"must be [low, high] with {low:g} <= low <= high <= {high:g}, got {value!r}; "
                "correct the range",
            )
        return float(value[0]), float(value[1])

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise self.fail(unknown[0], f"unknown key; remove it (known keys here: {known})")


def _stars(table: _Table) -> StarSettings:
    default = StarSettings()
    bright, faint = table.range("magnitudes", default.magnitudes, -30.0, 30.0)
    settings = StarSettings(
        n_stars=table.number("n_stars", default.n_stars, 1, integer=True),
        magnitudes=(bright, faint),
        count_slope=table.number("count_slope", default.count_slope, -5.0, 5.0),
        min_separation_px=table.number("min_separation_px", default.min_separation_px, 0.0),
        psf_sigma_px=table.number("psf_sigma_px", default.psf_sigma_px, 0.0, 20.0),
    )
    table.done()
    return settings


def _moon(table: _Table) -> MoonSettings:
    default = MoonSettings()
    settings = MoonSettings(
        angular_radius_deg=table.range("angular_radius_deg", default.angular_radius_deg, 0.01, 44),
        phase_deg=table.range("phase_deg", default.phase_deg, 0.0, 179.0),
        sun_angle_deg=table.range("sun_angle_deg", default.sun_angle_deg, -360.0, 360.0),
        centre_offset_px=table.range("centre_offset_px", default.centre_offset_px, 0.0, 1e4),
        shading=table.choice("shading", SHADINGS, default.shading),
    )
    table.done()
    return settings


def _file(table: _Table, key: str, default: str, base: Path) -> str:
    value = table.get(key, default)
    if not isinstance(value, str) or "\n" in value or "\0" in value:
        raise table.fail(key, f"must be a file name, got {value!r}")
    if not value:
        return value
    path = Path(value) if Path(value).is_absolute() else base / value
    if not path.is_file():
        raise table.fail(key, f"{path} is not a file; give the path of the file, from the spec")
    return str(path.resolve())


def _sky(table: _Table, base: Path) -> SkySettings:
    default = SkySettings()
    catalogue = table.get("catalogue", default.catalogue)
    if catalogue != "hipparcos":
        catalogue = _file(table, "catalogue", default.catalogue, base)
    zero_point = table.get("zero_point_e_per_s", "camera")
    irradiance = table.get("zero_point_w_m2", None)
    if irradiance is not None and zero_point != "camera":
        raise table.fail(
            "zero_point_w_m2",
            "and zero_point_e_per_s both give the zero point; keep one of them",
        )
    brightness = table.get("display_brightness", "auto")
    settings = SkySettings(
        catalogue=catalogue,
        magnitude_limit=table.number("magnitude_limit", default.magnitude_limit, -2.0, 12.0),
        epoch=table.number("epoch", default.epoch, 1900.0, 2200.0),
        zero_point_e_per_s=None
        if zero_point == "camera"
        else table.number("zero_point_e_per_s", zero_point, 1e-3, 1e15),
        zero_point_w_m2=None
        if irradiance is None
        else table.number("zero_point_w_m2", irradiance, 1e-20, 1.0),
        qe=table.number("qe", default.qe, 0.01, 1.0),
        double_separation_px=table.number(
            "double_separation_px", default.double_separation_px, 0.0, 100.0
        ),
        display_brightness=None
        if brightness == "auto"
        else table.number("display_brightness", brightness, MIN_BRIGHTNESS, 1.0),
    )
    table.done()
    return settings


def _triple(table: _Table, key: str, default: tuple, bound: float) -> tuple[float, float, float]:
    value = table.get(key, default)
    ok = isinstance(value, (list, tuple)) and len(value) == 3
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if not ok or not all(-bound <= v <= bound for v in value):  # NaN fails here
        raise table.fail(key, f"must be 3 numbers within +-{bound:g}, got {value!r}")
    return tuple(float(v) for v in value)


def _attitudes(table: _Table, base: Path) -> AttitudeSettings:
    default = AttitudeSettings()
    source = table.choice("source", ATTITUDE_SOURCES, default.source)
    settings = AttitudeSettings(
        source=source,
        file=_file(table, "file", "", base),
        start_ra_dec_roll_deg=_triple(table, "start_ra_dec_roll_deg", (0.0, 0.0, 0.0), 360.0),
        rate_deg_s=_triple(table, "rate_deg_s", (0.0, 0.0, 0.0), 90.0),
        interval_s=table.number("interval_s", default.interval_s, 1e-3, 86400.0),
        substeps=table.number("substeps", default.substeps, 1, 64, integer=True),
    )
    if source == "file" and not settings.file:
        raise table.fail("file", "missing: source 'file' reads its attitudes from a CSV file")
    if source != "file" and settings.file:
        raise table.fail("file", f"given with source {source!r}; remove it or set source 'file'")
    table.done()
    return settings


def _exposure(root: _Table) -> float | None:
    value = root.get("exposure_us", "auto")
    if value == "auto":
        return None
    if isinstance(value, str):
        raise root.fail("exposure_us", f"must be a number of microseconds or 'auto', got {value!r}")
    return root.number("exposure_us", value, 1.0)


def _settle(root: _Table) -> float | None:
    """settle_s, or None (omitted): the bench's settle time, [display] settle_ms."""
    if root.get("settle_s", None) is None:
        return None
    return root.number("settle_s", 0.0, 0.0, 60.0)


def campaign_spec_from_dict(data: dict, path: Path | str = "<campaign spec>") -> CampaignSpec:
    """Validate a parsed spec document."""
    path = Path(path)
    root = _Table(path, "", data)
    version = root.get("format_version")
    if version != FORMAT_VERSION:
        raise root.fail("format_version", f"is {version!r}; this workbench reads {FORMAT_VERSION}")
    kind = root.choice("kind", KINDS)
    for other in KIND_TABLES:
        if other in data and other not in KIND_TABLES_OF[kind]:
            raise root.fail(
                other, f"a [{other}] table in a {kind!r} campaign; remove it or change kind"
            )
    spec = CampaignSpec(
        kind=kind,
        frames=root.number("frames", _MISSING, 1, integer=True),
        seed=root.number("seed", 0, 0, integer=True),
        compensation=root.choice(
            "compensation", POINT_MODES, "pixelic" if kind == "moon" else "subpixel"
        ),
        exposure_us=_exposure(root),
        settle_s=_settle(root),
        stars=_stars(_Table(path, "stars", root.get("stars", {})))
        if kind == "stars"
        else StarSettings(),
        moon=_moon(_Table(path, "moon", root.get("moon", {})))
        if kind == "moon"
        else MoonSettings(),
        sky=_sky(_Table(path, "sky", root.get("sky", {})), path.parent)
        if kind == "sky"
        else SkySettings(),
        attitudes=_attitudes(_Table(path, "attitudes", root.get("attitudes", {})), path.parent)
        if kind == "sky"
        else AttitudeSettings(),
    )
    if kind == "moon" and spec.compensation != "pixelic":
        raise root.fail("compensation", "a Moon campaign uses the pixelic remap; set 'pixelic'")
    root.done()
    return spec


def load_campaign_spec(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec TOML file."""
    path = Path(path)
    return campaign_spec_from_dict(parse_toml(path, "campaign spec", RetinaError), path)
