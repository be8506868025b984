"""Builds the simulated devices of a profile around one shared twin (used by hardware.profile)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hardware.base import ProfileError, Stage, TemperatureProbe
from hardware.config import Section, non_negative, one_of, positive
from hardware.sim import optics
from hardware.sim.camera import SimCamera
from hardware.sim.clock import SimClock
from hardware.sim.display import SimDisplay
from hardware.sim.facility import DisplayGeometry, ErrorScales, FacilityErrors
from hardware.sim.probe import SimProbe
from hardware.sim.stage import SimStage
from hardware.sim.twin import SimTwin


class SimBuilder:
    """Reads [sim] and the sim devices' tables; draws the hidden errors from the seed."""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx
        self.section = ctx.root.table("sim", {})
        mode = self.section.get("clock", str, "realtime", check=one_of(("manual", "realtime")))
        self.clock = SimClock(mode)
        scale = self.section.get("error_scale", float, 1.0, check=non_negative)
        self.rail_origin_mm = self.section.get("rail_origin_mm", float, 100.0)
        self.sparse_limit = self.section.get("sparse_limit", int, 20000, check=non_negative)
        errors_seq, noise_seq = np.random.SeedSequence(ctx.seed).spawn(2)
        self.errors = FacilityErrors.draw(
            np.random.default_rng(errors_seq), ErrorScales.scaled(scale)
        )
        self.noise_rng = np.random.default_rng(noise_seq)
        self.display_device: SimDisplay | None = None
        self.peak_rate = 0.0
        self._layout: optics.ParaxialLayout | None = None
        self.twin: SimTwin | None = None

    def _fail(self, what: str) -> ProfileError:
        return ProfileError(f"{self.ctx.path}: {what}")

    def display(self, section: Section) -> SimDisplay:
        bits = section.get("bit_depth", int, 8, check=lambda v: None if 8 <= v <= 16 else "8..16")
        self.display_device = SimDisplay(
            name=section.get("name", str, "simulated OLED microdisplay"),
            width=section.get("width", int, 1920, check=positive),
            height=section.get("height", int, 1200, check=positive),
            pixel_pitch_mm=section.get("pixel_pitch_mm", float, 0.0096, check=positive),
            bit_depth=bits,
            nominal_gamma=section.get("nominal_gamma", float, 2.2, check=positive),
        )
        self.peak_rate = section.get("peak_rate_e_per_us", float, 14.0, check=positive)
        return self.display_device

    @property
    def layout(self) -> optics.ParaxialLayout:
        """Paraxial stage targets of the nominal design (the sim's stages start there)."""
        if self._layout is None:
            if self.display_device is None:
                raise self._fail("simulated stages need the simulated display ([display] sim)")
            o, preset = self.ctx.optics, self.ctx.preset
            screen_h = self.display_device.height * self.display_device.pixel_pitch_mm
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

    def stage(self, section: Section, role: str) -> SimStage:
        target = self.layout.as_dict()[role]
        position = section.get("position_mm", float, target)
        limits = section.floats("limits_mm", 2, (target - 25.0, target + 25.0))
        return SimStage(
            name=section.get("name", str, role),
            limits_mm=limits,
            position_mm=position,
            speed_mm_s=section.get("speed_mm_s", float, 2.0, check=positive),
            home_mm=section.get("home_mm", float, limits[0]),
            clock=self.clock,
        )

    def probe(self, section: Section) -> SimProbe:
        return SimProbe(
            name=section.get("name", str, "simulated probe"),
            celsius=section.get("celsius", float, 22.0),
            amplitude_c=section.get("drift_amplitude_c", float, 0.0, check=non_negative),
            period_s=section.get("drift_period_s", float, 86400.0, check=positive),
            clock=self.clock,
        )

    def camera(self, section: Section) -> SimCamera:
        if self.display_device is None:
            raise self._fail(
                "[camera] driver 'sim' renders the simulated display; use [display] sim"
            )
        d = self.display_device
        self.twin = SimTwin(
            DisplayGeometry(d.width, d.height, d.pixel_pitch_mm),
            self.ctx.optics,
            self.ctx.preset,
            self.errors,
            self.clock,
            self.noise_rng,
            d.radiometry.gamma,
            self.peak_rate,
            reference_celsius=20.0,
            sparse_limit=self.sparse_limit,
        )
        return SimCamera(
            name=section.get("name", str, f"simulated {self.ctx.preset.name}"),
            preset=self.ctx.preset,
            display=d,
            twin=self.twin,
            exposure_us=section.get("exposure_us", float, 10000.0),
            gain_db=section.get("gain_db", float, 0.0),
            frame_rate_hz=section.get("frame_rate_hz", float, 20.0, check=positive),
        )

    def finish(self, root: Section, stages: dict[str, Stage], probe: TemperatureProbe) -> dict:
        """Connect the twin to the stages and probe; the settings the Bench reports."""
        self.section.done()
        if self.twin is None:
            raise self._fail("simulated devices need the simulated camera ([camera] driver 'sim')")
        self.twin.stages = dict(stages)
        if isinstance(probe, SimProbe):
            self.twin.true_celsius = probe.true_celsius
            self.twin.set_reference_celsius(probe.true_celsius(0.0))
        return {
            "simulated": True,
            "clock": self.clock.mode,
            "paraxial_targets_mm": self.layout.as_dict(),
        }
