"""Reads the simulated devices of a profile and opens them around one shared twin."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np

from hardware.base import (
    CENTRING_ROLES,
    HardwareError,
    ProfileError,
    SettingError,
    Stage,
    TemperatureProbe,
)
from hardware.checks import check_setting
from hardware.config import Section, non_negative, one_of, positive, within
from hardware.coverage import facility_margin_mm, filled_height_mm
from hardware.profile_context import ProfileContext, display_settings
from hardware.sim import optics
from hardware.sim.camera import DEFAULT_READOUT_MS, SimCamera
from hardware.sim.clock import SimClock
from hardware.sim.display import DEFAULT_LATENCY_MS, DEFAULT_REFRESH_HZ, SimDisplay
from hardware.sim.facility import DisplayGeometry, ErrorScales, FacilityErrors
from hardware.sim.probe import SimProbe
from hardware.sim.radiometer import (
    MAX_AVERAGES,
    PANEL_WAVELENGTH_NM,
    WAVELENGTH_RANGE_NM,
    SimRadiometer,
)
from hardware.sim.stage import SimStage
from hardware.sim.twin import SimTwin

# A simulated bench opened without a seed is this one, every time: a calibration taken on it
# stays valid across restarts, self-tests and session restores ([sim] seed picks another twin).
DEFAULT_SEED = 1
RAIL_MM = (-10_000.0, 10_000.0)  # rail coordinates: a 20 m rail is a typo
RAIL = within(RAIL_MM)
MOUNT_TRAVEL_MM = 3.0  # the screen mount's lateral travel each way (a pair of micrometers)


class SimBuilder:
    """Parses [sim] and the sim devices' tables; draws the hidden errors from the seed."""

    def __init__(self, ctx: ProfileContext) -> None:
        self.ctx = ctx
        self.section = ctx.root.table("sim", {})
        mode = self.section.get("clock", str, "realtime", check=one_of(("manual", "realtime")))
        self.clock = SimClock(mode)
        scale = self.section.get("error_scale", float, 1.0, check=non_negative)
        self.rail_origin_mm = self.section.get("rail_origin_mm", float, 100.0, check=RAIL)
        self.sparse_limit = self.section.get("sparse_limit", int, 20000, check=non_negative)
        profile_seed = self.section.get("seed", int, DEFAULT_SEED, check=non_negative)
        self.seed = profile_seed if ctx.seed is None else ctx.seed
        seeds = np.random.SeedSequence(self.seed).spawn(5)
        errors_seq, noise_seq, panel_seq, frame_seq, self.radiometer_seq = seeds
        rng = np.random.default_rng(errors_seq)
        nominal = ctx.nominal  # no hidden errors: the twin is the nominal design
        scales = self._error_scales(ErrorScales.scaled(scale))
        self.errors = FacilityErrors.nominal() if nominal else FacilityErrors.draw(rng, scales)
        self.noise_seq = noise_seq  # the sensor's pool of normal samples
        self.panel_seq = panel_seq  # the panel's fixed pattern: the same whenever it opens
        self.frame_seq = frame_seq  # each camera frame's draws, keyed by what it shows
        self.display_settings: dict[str, Any] | None = None
        self.display_device: SimDisplay | None = None
        self.timing: dict[str, float] = {}  # the display's refresh and latency, camera's rate
        self.twin: SimTwin | None = None
        self._layout: optics.ParaxialLayout | None = None
        self.coverage_margin_mm = 0.0  # set with the layout

    def _error_scales(self, scaled: ErrorScales) -> ErrorScales:
        """[sim.errors]: sizes of chosen hidden errors (ErrorScales' names; the mounting
        tolerances a tolerance analysis draws), the others as error_scale makes them."""
        table = self.section.table("errors", {})
        given = {
            f.name: table.get(f.name, float, getattr(scaled, f.name), check=non_negative)
            for f in fields(ErrorScales)
        }
        table.done()
        return ErrorScales(**given)

    def _fail(self, what: str) -> ProfileError:
        return ProfileError(f"{self.ctx.path}: {what}")

    def display(self, section: Section, role: str) -> Callable[[], SimDisplay]:
        settings = display_settings(section, "simulated OLED microdisplay")
        self.display_settings = settings
        self.peak_rate = section.get("peak_rate_e_per_us", float, 14.0, check=positive)
        timing = {
            "refresh_hz": section.get("refresh_hz", float, DEFAULT_REFRESH_HZ, check=positive),
            "latency_ms": section.get("latency_ms", float, DEFAULT_LATENCY_MS, check=non_negative),
        }
        self.timing |= timing

        def open_display() -> SimDisplay:
            self.display_device = SimDisplay(clock=self.clock, **timing, **settings)
            return self.display_device

        return open_display

    @property
    def layout(self) -> optics.ParaxialLayout:
        """Stage targets of the nominal design (the sim's stages start there): the paraxial
        thin-lens layout, or the design's placement (first vertices, pupil) when traced."""
        if self._layout is None:
            if self.display_settings is None:
                raise self._fail("simulated stages need the simulated display ([display] sim)")
            o, preset = self.ctx.optics, self.ctx.preset
            d = self.display_settings
            screen_h = d["height"] * d["pixel_pitch_mm"]
            # the screen's image overfills the sensor by the design's margin (hardware.coverage)
            aspect = preset.sensor_width_mm / preset.sensor_height_mm
            try:
                self.coverage_margin_mm = facility_margin_mm(o, aspect, screen_h)
            except HardwareError as error:
                raise self._fail(f"[optics] coverage_margin_mm: {error}") from None
            screen_h = filled_height_mm(screen_h, self.coverage_margin_mm)
            traced = self.ctx.twin_optics
            if traced is not None:  # the design's placement for this camera and screen
                try:
                    rel = traced.nominal_positions_mm(screen_h)
                except ValueError as error:
                    raise self._fail(f"[optics] design: {error}") from None
                half = (
                    d["width"] * d["pixel_pitch_mm"] / 2.0,
                    d["height"] * d["pixel_pitch_mm"] / 2.0,
                )
                try:
                    traced.check_screen(screen_h, half)
                except ValueError as error:
                    raise self._fail(f"[display]: {error}") from None
                m = optics.magnification(o.collimator.focal_mm, o.design_fov_deg, screen_h)
                origin = self.rail_origin_mm
                self._layout = optics.ParaxialLayout(
                    origin,
                    origin + rel["relay"],
                    origin + rel["collimator"],
                    origin + rel["camera"],
                    m,
                )
                return self._layout
            relay = None
            if o.relay is not None:
                m = optics.magnification(o.collimator.focal_mm, o.design_fov_deg, screen_h)
                relay = (o.relay.focal_mm * (1.0 - m) + o.collimator.focal_mm, o.relay.radius_mm)
            gap = optics.optimal_camera_gap_mm(
                o.collimator.focal_mm,
                o.collimator.radius_mm,
                relay,
                o.design_fov_deg,
                preset.pupil_mm,
            )
            self._layout = optics.paraxial_layout(
                o.collimator.focal_mm,
                None if o.relay is None else o.relay.focal_mm,
                o.design_fov_deg,
                screen_h,
                gap,
                self.rail_origin_mm,
            )
        return self._layout

    def stage_defaults(self, role: str) -> tuple[float, tuple[float, float]]:
        """Paraxial target of a role's stage and default soft limits (+-25 mm around it); the
        screen mount's lateral axes start at 0 within +-MOUNT_TRAVEL_MM."""
        if role in CENTRING_ROLES:
            return 0.0, (-MOUNT_TRAVEL_MM, MOUNT_TRAVEL_MM)
        target = self.layout.as_dict()[role]
        return target, (target - 25.0, target + 25.0)

    def stage(self, section: Section, role: str) -> Callable[[], SimStage]:
        target, default_limits = self.stage_defaults(role)
        limits = section.floats("limits_mm", 2, default_limits)
        if any(RAIL(value) for value in limits) or not limits[0] < limits[1]:
            raise self._fail(
                f"[stages.{role}] limits_mm {list(limits)}: give [low, high] with low < high, "
                f"both within {RAIL_MM[0]:g}..{RAIL_MM[1]:g} mm"
            )
        settings = {
            "name": section.get("name", str, role),
            "limits_mm": limits,
            "position_mm": section.get("position_mm", float, target, check=RAIL),
            "speed_mm_s": section.get("speed_mm_s", float, 2.0, check=positive),
            "home_mm": section.get("home_mm", float, limits[0], check=RAIL),
        }
        return lambda: SimStage(clock=self.clock, **settings)

    def probe(self, section: Section, role: str) -> Callable[[], SimProbe]:
        settings = {
            "name": section.get("name", str, "simulated probe"),
            "celsius": section.get("celsius", float, 22.0),
            "amplitude_c": section.get("drift_amplitude_c", float, 0.0, check=non_negative),
            "period_s": section.get("drift_period_s", float, 86400.0, check=positive),
        }
        return lambda: SimProbe(clock=self.clock, **settings)

    def camera(self, section: Section, role: str) -> Callable[[], SimCamera]:
        if self.ctx.drivers.get("display") != "sim":
            raise self._fail(
                "[camera] driver 'sim' renders the simulated display; use [display] sim"
            )
        settings = {
            "name": section.get("name", str, f"simulated {self.ctx.preset.name}"),
            "preset": self.ctx.preset,
            "exposure_us": section.get("exposure_us", float, 10000.0),
            "gain_db": section.get("gain_db", float, 0.0),
            "frame_rate_hz": section.get("frame_rate_hz", float, 20.0, check=positive),
            "readout_ms": section.get("readout_ms", float, DEFAULT_READOUT_MS, check=non_negative),
        }
        self.timing |= {key: settings[key] for key in ("frame_rate_hz", "readout_ms")}
        preset = self.ctx.preset
        try:
            check_setting(
                "[camera]", "exposure_us", settings["exposure_us"], preset.exposure_range_us
            )
            check_setting("[camera]", "gain_db", settings["gain_db"], preset.gain_range_db)
        except SettingError as error:
            raise self._fail(str(error)) from error

        def open_camera() -> SimCamera:
            d = self.display_device
            self.twin = SimTwin(
                DisplayGeometry(d.width, d.height, d.pixel_pitch_mm),
                self.ctx.optics,
                preset,
                self.errors,
                self.clock,
                self.noise_seq,
                np.random.default_rng(self.panel_seq),
                self.frame_seq,
                d.radiometry.gamma,
                self.peak_rate,
                sparse_limit=self.sparse_limit,
                twin_optics=self.ctx.twin_optics,
            )
            return SimCamera(display=d, twin=self.twin, **settings)

        return open_camera

    def radiometer(self, section: Section, role: str) -> Callable[[], SimRadiometer]:
        """The power meter at the camera pupil (it reads the twin, so it opens after the camera)."""
        settings = {
            "name": section.get("name", str, "simulated power meter"),
            "wavelength_nm": section.get(
                "wavelength_nm", float, PANEL_WAVELENGTH_NM, check=within(WAVELENGTH_RANGE_NM)
            ),
            "averages": section.get("averages", int, 100, check=within((1, MAX_AVERAGES))),
        }

        def open_radiometer() -> SimRadiometer:
            if self.twin is None:
                raise HardwareError(
                    "the simulated power meter reads the twin the simulated camera opens; "
                    "open the camera first (it failed or is not simulated)"
                )
            rng = np.random.default_rng(self.radiometer_seq)
            return SimRadiometer(
                twin=self.twin, display=self.display_device, clock=self.clock, rng=rng, **settings
            )

        return open_radiometer

    def check(self, root: Section) -> None:
        """Checks once every table was read."""
        self.section.done()
        if self.ctx.drivers.get("camera") != "sim":
            raise self._fail("simulated devices need the simulated camera ([camera] driver 'sim')")

    def connect(self, stages: dict[str, Stage], probe: TemperatureProbe) -> dict:
        """Attach the opened stages and probe to the twin; the settings the Bench reports."""
        self.twin.attach(stages, probe.true_celsius if isinstance(probe, SimProbe) else None)
        return {
            "simulated": True,
            "seed": self.seed,
            "nominal": self.ctx.nominal,
            "clock": self.clock.mode,
            "timing": dict(self.timing),
            "paraxial_targets_mm": self.layout.as_dict(),
            "coverage_margin_mm": self.coverage_margin_mm,
        }
