"""The digital twin behind the simulated devices: hidden errors, state, cached maps, rendering."""

from __future__ import annotations

import threading
from collections.abc import Callable

import cv2
import numpy as np

from hardware.base import FacilityOptics, Stage
from hardware.presets import CameraPreset
from hardware.sim.clock import SimClock
from hardware.sim.facility import DisplayGeometry, FacilityErrors, FacilityModel, FacilityState
from hardware.sim.render import DenseMaps, SensorModel, dense_maps, render_dense, render_sparse

DEFAULT_CELSIUS = 20.0  # the room, when the probe is not simulated


class SimTwin:
    """The facility behind the simulated devices. Its hidden errors are private; see sim.truth."""

    def __init__(
        self,
        display: DisplayGeometry,
        optics_spec: FacilityOptics,
        camera: CameraPreset,
        errors: FacilityErrors,
        clock: SimClock,
        noise_rng: np.random.Generator,
        panel_rng: np.random.Generator,
        jitter_rng: np.random.Generator,
        nominal_gamma: float,
        peak_rate_e_per_us: float,
        sparse_limit: int,
    ) -> None:
        self.display, self.optics, self.camera, self.clock = display, optics_spec, camera, clock
        self._errors = errors
        self._sensor = SensorModel(camera.noise, camera.bit_depth, noise_rng)
        self._true_gamma = nominal_gamma + errors.gamma_offset
        # fixed pattern of the panel: each OLED pixel's emission relative to the nominal one
        shape = (display.height, display.width)
        self._emission = 1.0 + errors.emission_rms * panel_rng.standard_normal(shape, np.float32)
        self._jitter_rng = jitter_rng
        ifov_rad = camera.pixel_pitch_mm / camera.focal_length_mm
        self._jitter_px = errors.jitter_rad / ifov_rad
        self._spot_jitter_px = errors.spot_jitter_rad / ifov_rad
        self._peak_rate = peak_rate_e_per_us
        self.sparse_limit = sparse_limit
        self.stages: dict[str, Stage] = {}
        self._reference_celsius = DEFAULT_CELSIUS
        self._true_celsius: Callable[[float], float] = lambda t: DEFAULT_CELSIUS
        self._model: FacilityModel | None = None
        self._maps: tuple[FacilityState, DenseMaps] | None = None
        self._lock = threading.RLock()

    def attach(
        self, stages: dict[str, Stage], true_celsius: Callable[[float], float] | None
    ) -> None:
        """Follow these stages and this temperature history (the drift is zero at its start)."""
        self.stages = dict(stages)
        if true_celsius is not None:
            self._true_celsius = true_celsius
            self._reference_celsius = true_celsius(0.0)
        self._model = None

    def state(self) -> FacilityState:
        positions = tuple((role, float(stage.position_mm)) for role, stage in self.stages.items())
        return FacilityState(positions, round(self._true_celsius(self.clock.now()), 2))

    def model(self) -> FacilityModel:
        """The exact map of the current state (rebuilt when a stage or the temperature moved)."""
        with self._lock:
            state = self.state()
            if self._model is None or self._model.state != state:
                self._model = FacilityModel(
                    self.display,
                    self.optics,
                    self.camera,
                    self._errors,
                    state,
                    self._reference_celsius,
                )
            return self._model

    def emission(self, xy_px: np.ndarray) -> np.ndarray:
        """Relative emission of the screen pixels containing these points (1: nominal)."""
        cols, rows = np.rint(xy_px).astype(np.int64).T
        inside = (cols >= 0) & (cols < self.display.width) & (rows >= 0)
        inside &= rows < self.display.height
        out = np.zeros(len(cols), dtype=np.float64)
        out[inside] = self._emission[rows[inside], cols[inside]]
        return out

    def _dense_maps(self, model: FacilityModel) -> DenseMaps:
        if self._maps is None or self._maps[0] != model.state:
            self._maps = (model.state, dense_maps(model))
        return self._maps[1]

    def radiance_rate(self, dn: np.ndarray, bit_depth: int) -> np.ndarray:
        """Photo-electrons per microsecond at 0 dB from a nominal pixel at these DN (true curve)."""
        level = dn.astype(np.float32) / np.float32((1 << bit_depth) - 1)
        return np.float32(self._peak_rate) * level ** np.float32(self._true_gamma)

    def render(
        self, frame: np.ndarray, bit_depth: int, exposure_us: float, gain_db: float
    ) -> np.ndarray:
        """The camera's DN image of a display frame."""
        with self._lock:
            model = self.model()
            lit = np.flatnonzero(frame)
            # the frame's LoS jitter (vibration, air in the enclosure): common to all spots
            shift = self._jitter_rng.normal(0.0, self._jitter_px, 2)
            if len(lit) <= self.sparse_limit:
                rows, cols = np.divmod(lit, frame.shape[1])
                xy = np.column_stack([cols, rows]).astype(np.float64)
                rate = self.radiance_rate(frame.ravel()[lit], bit_depth)
                rate *= self._emission.ravel()[lit]
                shift = shift + self._jitter_rng.normal(0.0, self._spot_jitter_px, (len(lit), 2))
                rate = render_sparse(model, xy, rate, shift)
            else:
                if bit_depth <= 8:  # a LUT is cheaper than the power per pixel
                    lut = self.radiance_rate(np.arange(256), bit_depth)
                    radiance = cv2.LUT(frame, lut.reshape(1, 256))
                else:
                    radiance = self.radiance_rate(frame, bit_depth)
                cv2.multiply(radiance, self._emission, radiance)
                rate = render_dense(radiance, self._dense_maps(model), tuple(shift))
            electrons = rate * np.float32(exposure_us)
            return self._sensor.readout(electrons, gain_db)
