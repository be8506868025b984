"""A simulated motorised stage: moves at a constant speed in the twin's simulated time."""

from __future__ import annotations

from typing import Literal

from hardware.base import DeviceTimeoutError
from hardware.checks import check_stage_target
from hardware.sim.clock import SimClock


class SimStage:
    kind: Literal["motorised", "manual"] = "motorised"

    def __init__(
        self,
        name: str,
        limits_mm: tuple[float, float],
        position_mm: float,
        speed_mm_s: float,
        home_mm: float,
        clock: SimClock,
    ) -> None:
        self.name, self.limits_mm, self.speed_mm_s, self.home_mm = (
            name,
            limits_mm,
            speed_mm_s,
            home_mm,
        )
        check_stage_target(name, position_mm, limits_mm)
        self._clock = clock
        # the current move: (start mm, target mm, start time s, arrival time s)
        self._move = (position_mm, position_mm, clock.now(), clock.now())

    @property
    def position_mm(self) -> float:
        start, target, t0, t1 = self._move
        now = self._clock.now()
        if now >= t1:
            return target
        return start + (target - start) * (now - t0) / (t1 - t0)

    @property
    def target_mm(self) -> float:
        """Where the current move ends (the position once the stage has settled)."""
        return self._move[1]

    @property
    def is_moving(self) -> bool:
        return self._clock.now() < self._move[3]

    def move_to(self, target_mm: float) -> None:
        target = check_stage_target(self.name, target_mm, self.limits_mm)
        start, now = self.position_mm, self._clock.now()
        self._move = (start, target, now, now + abs(target - start) / self.speed_mm_s)

    def move_by(self, delta_mm: float) -> None:
        self.move_to(self._move[1] + delta_mm)

    def home(self) -> None:
        self.move_to(self.home_mm)

    def stop(self) -> None:
        here, now = self.position_mm, self._clock.now()
        self._move = (here, here, now, now)

    def wait(self, timeout_s: float | None = None) -> None:
        """Returns when the move is over; simulated time jumps ahead instead of sleeping."""
        remaining = self._move[3] - self._clock.now()
        if remaining <= 0:
            return
        if timeout_s is not None and remaining > timeout_s:
            self._clock.advance(timeout_s)
            raise DeviceTimeoutError(
                f"stage '{self.name}' still moving after {timeout_s:g} s "
                f"({remaining - timeout_s:.2f} s to go); wait longer or stop it"
            )
        self._clock.advance(remaining)
