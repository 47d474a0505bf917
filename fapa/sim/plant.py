"""What the run loop sends to a plant each tick, and what it needs of a plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fapa.mpc import LipState
from fapa.swing import SwingState


@dataclass(frozen=True)
class Command:
    """What the gait generator sends to a plant for one tick.

    Attributes:
        zmp_velocity: (3,) ZMP velocity [m/s] (template plant input).
        com_now: the gait generator's state at the start of the tick.
        com_reference: LIP state at the end of the tick.
        left: left sole reference.
        right: right sole reference.
        support: ``"double"``, ``"left"`` or ``"right"``.
    """

    zmp_velocity: np.ndarray
    com_now: LipState
    com_reference: LipState
    left: SwingState
    right: SwingState
    support: str


class Plant(Protocol):
    """What the loop needs of a plant."""

    mass: float

    def measure_com(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured CoM position and velocity (3,), (3,) [m], [m/s]."""

    def pushed_velocity(self) -> np.ndarray:
        """CoM velocity change (3,) [m/s] of the last tick attributed to external forces."""

    def step(self, command: Command, dt: float) -> None:
        """Advance the plant by dt [s]."""

    def failure(self) -> str | None:
        """Why the robot fell, if it did."""

    def annotate(self) -> dict[str, Any]:
        """Extra TickRecord fields (measured soles, contact forces, body poses)."""
