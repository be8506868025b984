"""The digital twin behind the simulated devices: hidden errors, state, cached maps, rendering."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence

import cv2
import numpy as np
from scipy.interpolate import RectBivariateSpline

from hardware.base import FacilityOptics, HardwareError, Stage
from hardware.presets import CameraPreset
from hardware.sim.clock import SimClock
from hardware.sim.facility import DisplayGeometry, FacilityErrors, FacilityModel, FacilityState
from hardware.sim.render import (
    DenseMaps,
    SensorModel,
    SparseCanvas,
    dense_maps,
    moved_maps,
    pixel_stencil,
    render_dense,
    render_sparse,
)
from hardware.sim.stage import SimStage
from hardware.twin_optics import TracedMap, TwinOptics

DEFAULT_CELSIUS = 20.0  # the room, when the probe is not simulated
TRANSMISSION_STEP_PX = 8  # screen spacing of the exact vignetting samples of the pupil map
TRACED_CACHE = 16  # traced optics kept, by stage positions (a stage going back and forth)


class SimTwin:
    """The facility behind the simulated devices. Its hidden errors are private; see sim.truth."""

    def __init__(
        self,
        display: DisplayGeometry,
        optics_spec: FacilityOptics,
        camera: CameraPreset,
        errors: FacilityErrors,
        clock: SimClock,
        noise_seed: np.random.SeedSequence,
        panel_rng: np.random.Generator,
        frame_seed: np.random.SeedSequence,
        nominal_gamma: float,
        peak_rate_e_per_us: float,
        sparse_limit: int,
        twin_optics: TwinOptics | None = None,
    ) -> None:
        self.display, self.optics, self.camera, self.clock = display, optics_spec, camera, clock
        self._errors = errors
        self._sensor = SensorModel(camera.noise, camera.bit_depth, noise_seed)
        self._true_gamma = nominal_gamma + errors.gamma_offset
        # fixed pattern of the panel: each OLED pixel's emission relative to the nominal one
        shape = (display.height, display.width)
        self._emission = 1.0 + errors.emission_rms * panel_rng.standard_normal(shape, np.float32)
        self._frame_seed = frame_seed
        self._jitter_px = errors.jitter_rad / camera.ifov_rad
        self._spot_jitter_px = errors.spot_jitter_rad / camera.ifov_rad
        self._peak_rate = peak_rate_e_per_us
        self.sparse_limit = sparse_limit
        self.stages: dict[str, Stage] = {}
        self._reference_celsius = DEFAULT_CELSIUS
        self._true_celsius: Callable[[float], float] = lambda t: DEFAULT_CELSIUS
        self._model: FacilityModel | None = None
        self._maps: tuple[FacilityState, DenseMaps] | None = None  # the newest exact maps
        self._building: FacilityState | None = None  # exact maps being built in the background
        self._maps_ready = threading.Condition()
        self._lock = threading.RLock()
        self._pupil_map: tuple[FacilityState, np.ndarray] | None = None
        # the lit pixels' stencil of the last sparse scene: (model, their digest, stencil)
        self._stencil: tuple[FacilityModel, bytes, np.ndarray] | None = None
        self._canvas: SparseCanvas | None = None  # the sparse render's buffers (made at need)
        self._twin_optics = twin_optics
        self._traced: OrderedDict[tuple, TracedMap] = OrderedDict()  # by stage positions
        self._traced_lock = threading.Lock()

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

    def settled_state(self) -> FacilityState:
        """The state once every moving stage has reached its target (temperature as it is now)."""
        now = self.state()
        positions = tuple(
            (role, float(stage.target_mm) if isinstance(stage, SimStage) else position)
            for (role, position), stage in zip(now.positions_mm, self.stages.values(), strict=True)
        )
        return FacilityState(positions, now.celsius)

    def model(self) -> FacilityModel:
        """The exact map of the current state (rebuilt when a stage or the temperature moved)."""
        with self._lock:
            state = self.state()
            if self._model is None or self._model.state != state:
                self._model = self._model_of(state)
            return self._model

    def _model_of(self, state: FacilityState) -> FacilityModel:
        traced = None if self._twin_optics is None else self._traced_map(state.positions_mm)
        return FacilityModel(
            self.display,
            self.optics,
            self.camera,
            self._errors,
            state,
            self._reference_celsius,
            traced,
        )

    def _traced_map(self, positions: tuple[tuple[str, float], ...]) -> TracedMap:
        """The traced optics of these stage readings (the temperature does not change them)."""
        with self._traced_lock:
            if positions in self._traced:
                self._traced.move_to_end(positions)
                return self._traced[positions]
        placement = self._errors.placement_mm
        true = {role: z + placement.get(role, 0.0) for role, z in positions}
        pose = self._errors.pose(true, len(self._twin_optics.elements))
        d = self.display
        half = (d.width * d.pixel_pitch_mm / 2.0, d.height * d.pixel_pitch_mm / 2.0)
        try:
            traced = self._twin_optics.traced_map(pose, half)
        except ValueError as error:
            raise HardwareError(f"the simulated bench: {error}") from None
        with self._traced_lock:
            self._traced[positions] = traced
            while len(self._traced) > TRACED_CACHE:
                self._traced.popitem(last=False)
        return traced

    def emission(self, xy_px: np.ndarray) -> np.ndarray:
        """Relative emission of the screen pixels containing these points (1: nominal)."""
        cols, rows = np.rint(xy_px).astype(np.int64).T
        inside = (cols >= 0) & (cols < self.display.width) & (rows >= 0)
        inside &= rows < self.display.height
        out = np.zeros(len(cols), dtype=np.float64)
        out[inside] = self._emission[rows[inside], cols[inside]]
        return out

    def _dense_maps(self, model: FacilityModel) -> DenseMaps:
        """The exact maps of the model's state: the background build of it when one runs."""
        with self._maps_ready:
            while self._building == model.state:
                self._maps_ready.wait()
            if self._maps is not None and self._maps[0] == model.state:
                return self._maps[1]
        maps = dense_maps(model)
        with self._maps_ready:
            self._maps = (model.state, maps)
        return maps

    def _moving_maps(self, model: FacilityModel) -> DenseMaps:
        """Maps for a frame while stages move, in far less than a rebuild: the newest exact maps
        moved to this state to first order (render.moved_maps), while the exact maps of the
        state the stages are heading for are built on a background thread."""
        with self._maps_ready:
            newest = self._maps
            if newest is not None and newest[0] == model.state:
                return newest[1]
            settled = self.settled_state()
            if self._building is None and (newest is None or newest[0] != settled):
                self._building = settled
                threading.Thread(
                    target=self._build_maps, args=(self._model_of(settled),), daemon=True
                ).start()
        if newest is None:  # nothing to move from yet (the first frame of the twin)
            return self._dense_maps(model)
        return moved_maps(newest[1], model)

    def _build_maps(self, model: FacilityModel) -> None:
        try:
            maps = dense_maps(model)
            with self._maps_ready:
                self._maps = (model.state, maps)
        finally:
            with self._maps_ready:
                self._building = None
                self._maps_ready.notify_all()

    def radiance_rate(self, dn: np.ndarray, bit_depth: int) -> np.ndarray:
        """Photo-electrons per microsecond at 0 dB from a nominal pixel at these DN (true curve)."""
        level = dn.astype(np.float32) / np.float32((1 << bit_depth) - 1)
        return np.float32(self._peak_rate) * level ** np.float32(self._true_gamma)

    def _transmission_map(self, model: FacilityModel) -> np.ndarray:
        """Every screen pixel's share of the camera pupil (vignetting) in the model's state:
        exact on a coarse grid, bilinear in between."""
        if self._pupil_map is None or self._pupil_map[0] != model.state:
            d, step = self.display, TRANSMISSION_STEP_PX
            cols = np.arange(0, d.width + step - 1, step, dtype=np.float64)
            rows = np.arange(0, d.height + step - 1, step, dtype=np.float64)
            grid = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2)
            coarse = model.transmission(grid).reshape(len(rows), len(cols))
            spline = RectBivariateSpline(rows, cols, coarse, kx=1, ky=1)
            full = spline(np.arange(d.height), np.arange(d.width)).astype(np.float32)
            self._pupil_map = (model.state, full)
        return self._pupil_map[1]

    def pupil_rate(self, frame: np.ndarray, bit_depth: int, brightness: float = 1.0) -> float:
        """The light a display frame sends into the camera pupil, in the camera's photo-electrons
        per microsecond at 0 dB as if its sensor caught every ray there (field stop aside):
        true radiance x emission x vignetting, summed over the screen (what a power meter at
        the pupil reads, up to its scale)."""
        with self._lock:
            transmission = self._transmission_map(self.model())
        if bit_depth <= 8:
            lut = self.radiance_rate(np.arange(256), bit_depth)
            radiance = cv2.LUT(frame, lut.reshape(1, 256))
        else:
            radiance = self.radiance_rate(frame, bit_depth)
        cv2.multiply(radiance, self._emission, radiance)
        total = np.dot(radiance.ravel().astype(np.float64), transmission.ravel())
        return float(brightness) * float(total)

    def frame_rng(self, key: tuple[int, ...]) -> np.random.Generator:
        """The generator of one camera frame's random draws (noise, jitter): a function of the seed
        and the key alone, so a frame is the same whatever was grabbed before it."""
        seed = self._frame_seed
        return np.random.default_rng(
            np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, *key))
        )

    def render(
        self,
        scenes: Sequence[tuple[np.ndarray, float]],
        bit_depth: int,
        exposure_us: float,
        gain_db: float,
        key: tuple[int, ...],
        brightness: float = 1.0,
    ) -> np.ndarray:
        """The camera's DN image of display frames at a luminance setting (`brightness` of full),
        each frame lit for its share of the exposure (one frame: share 1); key names the grab (see
        frame_rng)."""
        rng = self.frame_rng(key)
        with self._lock:
            model = self.model()
            # the frame's LoS jitter (vibration, air in the enclosure): common to all spots
            shift = rng.normal(0.0, self._jitter_px, 2)
            if len(scenes) == 1:
                rate = self._rate(model, scenes[0][0], bit_depth, shift, rng)
            else:  # a refresh switched the frames during the exposure: both, in proportion
                rate = sum(
                    np.float32(share) * self._rate(model, frame, bit_depth, shift, rng)
                    for frame, share in scenes
                )
            electrons = np.multiply(rate, np.float32(exposure_us * brightness), out=rate)
            return self._sensor.readout(electrons, gain_db, rng)

    def _stencil_of(self, model: FacilityModel, xy: np.ndarray) -> np.ndarray:
        """The `pixel_stencil` of these lit pixels, kept while the scene and the state last (a
        live view grabs one scene over and over)."""
        digest = hashlib.blake2b(xy.tobytes(), digest_size=16).digest()
        kept = self._stencil
        if kept is None or kept[0] is not model or kept[1] != digest:
            self._stencil = kept = (model, digest, pixel_stencil(model, xy))
        return kept[2]

    def _rate(
        self,
        model: FacilityModel,
        frame: np.ndarray,
        bit_depth: int,
        shift: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Photo-electrons per microsecond at 0 dB on each camera pixel from a display frame."""
        if cv2.countNonZero(frame) <= self.sparse_limit:
            lit = cv2.findNonZero(frame)  # (x, y) row by row, as np.flatnonzero orders them
            xy = np.zeros((0, 2)) if lit is None else lit.reshape(-1, 2).astype(np.float64)
            cols, rows = xy.astype(np.int64).T
            rate = self.radiance_rate(frame[rows, cols], bit_depth)
            rate *= self._emission[rows, cols]
            shift = shift + rng.normal(0.0, self._spot_jitter_px, (len(xy), 2))
            if self._canvas is None:
                self._canvas = SparseCanvas((self.camera.width, self.camera.height))
            stencil = self._stencil_of(model, xy)
            return render_sparse(model, xy, rate, shift, stencil, self._canvas)
        if bit_depth <= 8:  # a LUT is cheaper than the power per pixel
            lut = self.radiance_rate(np.arange(256), bit_depth)
            radiance = cv2.LUT(frame, lut.reshape(1, 256))
        else:
            radiance = self.radiance_rate(frame, bit_depth)
        cv2.multiply(radiance, self._emission, radiance)
        moving = any(stage.is_moving for stage in self.stages.values())
        maps = self._moving_maps(model) if moving else self._dense_maps(model)
        return render_dense(radiance, maps, tuple(shift))
