"""What the run loop sends to a plant each tick, what it needs of a plant, and the plant factory."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from fapa.mpc import LipState
from fapa.robot import GRAVITY
from fapa.swing import SwingState

if TYPE_CHECKING:
    from fapa.plan import Plan
    from fapa.robot import RobotParams
    from fapa.scene import Scene
    from fapa.sim.push import Push
    from fapa.sim.sensors import Sensing
    from fapa.stabilizer import Stabilizer
    from fapa.viz import BodyMesh


@dataclass(frozen=True)
class Command:
    """What the gait generator sends to a plant for one tick.

    Attributes:
        zmp_velocity: (3,) ZMP velocity [m/s] (template plant input).
        com_now: the reference state at the start of the tick.
        com_reference: the reference state at the end of the tick.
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
    """Mass [kg] that turns a push acceleration into a force (1 on the template)."""

    def measure_com(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured or estimated CoM position and velocity (3,), (3,) [m], [m/s]."""
        ...

    def pushed_velocity(self) -> np.ndarray:
        """CoM velocity change (3,) [m/s] of the last tick attributed to external forces."""
        ...

    def stabilizer(self, eta: float, dt: float) -> Stabilizer:
        """The stabilizer between IS-MPC and this plant's kinematic controller."""
        ...

    def step(self, command: Command, dt: float) -> None:
        """Advance the plant by dt [s]."""
        ...

    def set_pushes(self, pushes: tuple[Push, ...]) -> None:
        """Replace the run's pushes (none of either may have started)."""
        ...

    def failure(self) -> str | None:
        """Why the robot fell, if it did."""
        ...

    def off_plan(self, plan: Plan) -> str | None:
        """At the plan's end: why the robot does not stand on its last two footsteps, if so."""
        ...

    def steps_taken(self, plan: Plan, t: float) -> int:
        """Footsteps of the plan taken by time ``t`` [s] (touchdowns where they are sensed)."""
        ...

    def annotate(self) -> dict[str, Any]:
        """Extra TickRecord fields (measured soles, contact forces, body poses)."""
        ...

    def timing(self) -> dict[str, float]:
        """The plant's own split of its tick time, name → total wall time [s]."""
        ...

    def meshes(self) -> list[BodyMesh]:
        """The robot's meshes for the recording (none for the template)."""
        ...

    def estimation(self) -> dict[str, Any] | None:
        """The estimate's errors against the truth (full-body plants), for the summary."""
        ...


def make_plant(
    plant: str,
    robot: RobotParams,
    scene: Scene,
    plan: Plan,
    pushes: tuple[Push, ...],
    eta: float,
    sensing: Sensing = "noisy",
    seed: int = 0,
) -> Plant:
    """The plant of a run: ``"template"`` (the 3D LIP) or a full-body robot's name.

    The template starts on the first anchor of the plan at the rest height;
    a full-body robot stands on the plan's first two footsteps.
    """
    if plant == "template":
        from fapa.sim.template import TemplateRunPlant

        a0 = plan.anchor(0)
        rest = LipState(np.array([a0[0], a0[1], a0[2] + GRAVITY / eta**2]), np.zeros(3), a0.copy())
        return TemplateRunPlant(eta, rest, pushes)
    from fapa.sim.fullbody_run import FullBodyRunPlant

    return FullBodyRunPlant(robot, scene.blocks, plan, pushes, sensing=sensing, seed=seed)
