"""A manual stage: the operator sets the position by hand and confirms it through a prompt."""

from __future__ import annotations

from typing import Literal

from hardware.base import OperationCancelledError, OperatorPrompt, SoftLimitError
from hardware.checks import check_stage_target


class ManualStage:
    """Each move asks the operator (the GUI's OperatorPrompt) to set and confirm the position.

    The confirmed reading becomes the position (it may differ from the target: the operator reads
    the vernier). A cancelled prompt raises OperationCancelledError and nothing changes.
    """

    kind: Literal["motorised", "manual"] = "manual"
    is_moving = False

    def __init__(
        self,
        name: str,
        limits_mm: tuple[float, float],
        position_mm: float,
        home_mm: float,
        operator: OperatorPrompt | None,
    ) -> None:
        self.name, self.limits_mm, self.home_mm = name, limits_mm, home_mm
        self._position = check_stage_target(name, position_mm, limits_mm)
        self._operator = operator

    @property
    def position_mm(self) -> float:
        return self._position

    def move_to(self, target_mm: float) -> None:
        target = check_stage_target(self.name, target_mm, self.limits_mm)
        if self._operator is None:
            raise OperationCancelledError(
                f"stage '{self.name}' is moved by hand and no operator prompt is connected; "
                "pass operator= to load_bench (the GUI supplies one)"
            )
        confirmed = self._operator(self.name, target)
        if confirmed is None:
            raise OperationCancelledError(
                f"stage '{self.name}': the operator cancelled the move; it stays at "
                f"{self._position:.2f} mm"
            )
        low, high = self.limits_mm
        if not low <= float(confirmed) <= high:
            raise SoftLimitError(
                f"stage '{self.name}': the operator confirmed {float(confirmed):.3f} mm, outside "
                f"the soft limits [{low:g}, {high:g}] mm; set the stage inside them"
            )
        self._position = float(confirmed)

    def move_by(self, delta_mm: float) -> None:
        self.move_to(self._position + delta_mm)

    def home(self) -> None:
        self.move_to(self.home_mm)

    def stop(self) -> None:
        """Nothing moves on its own."""

    def wait(self, timeout_s: float | None = None) -> None:
        """A confirmed manual move is already complete."""
