"""The template plant: the 3D LIP itself, integrated exactly (the paper's setting).

It is the model IS-MPC predicts with, so nominal walking is exact. Pushes are
CoM accelerations held for their duration, applied inside the integration
(the interval is split at the push's start and end).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING, Any

import numpy as np

from fapa.model import lip_flow
from fapa.mpc import LipState
from fapa.sim.plant import Command
from fapa.sim.push import Push
from fapa.stabilizer import Passthrough, Stabilizer

if TYPE_CHECKING:
    from fapa.plan import Plan
    from fapa.viz import BodyMesh


@dataclass
class TemplatePlant:
    """3D LIP plant with pushes.

    Attributes:
        eta: natural frequency η [1/s].
        state: current state (world frame).
        pushes: the pushes of the run.
        mass: mass used to report push forces [kg] (1 for the template).
    """

    eta: float
    state: LipState
    pushes: Sequence[Push] = ()
    mass: float = 1.0
    t: float = 0.0

    def step(self, zmp_velocity: np.ndarray, dt: float) -> None:
        """Advance by dt [s] with a constant ZMP velocity [m/s] and the active pushes."""
        t0, t1 = self.t, self.t + dt
        cuts = {t0, t1}
        for p in self.pushes:
            for c in (p.t, p.t_end):
                if t0 < c < t1:
                    cuts.add(c)
        edges = sorted(cuts)
        m = self.state.as_matrix()
        for a, b in pairwise(edges):
            mid = 0.5 * (a + b)
            acc = np.zeros(3)
            for p in self.pushes:
                if p.t <= mid < p.t_end:
                    acc += p.acceleration
            m = lip_flow(self.eta, m, zmp_velocity, b - a, acc)
        self.state = LipState.from_matrix(m)
        self.t = t1


class TemplateRunPlant:
    """The template plant behind the run loop's :class:`fapa.sim.plant.Plant` protocol."""

    def __init__(self, eta: float, state: LipState, pushes: tuple[Push, ...]) -> None:
        self.plant = TemplatePlant(eta, state, pushes)
        self.mass = 1.0
        self._last_dt = 0.0

    def measure_com(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.plant.state
        return s.com.copy(), s.com_velocity.copy()

    def pushed_velocity(self) -> np.ndarray:
        """The pushes' exact velocity change over the last tick [m/s] (A × overlap)."""
        p = self.plant
        dt = self._last_dt
        return sum(
            (push.acceleration * push.overlap(p.t - dt, p.t) for push in p.pushes), np.zeros(3)
        )

    def set_pushes(self, pushes: tuple[Push, ...]) -> None:
        self.plant.pushes = tuple(pushes)

    def step(self, command: Command, dt: float) -> None:
        self._last_dt = dt
        p = self.plant
        if not any(push.overlap(p.t, p.t + dt) > 0.0 for push in p.pushes):
            # Unpushed, the plant is the model the gait generator just integrated
            # from this very state: take its prediction instead of integrating again.
            p.state = command.com_reference
            p.t += dt
            return
        p.step(command.zmp_velocity, dt)

    def stabilizer(self, eta: float, dt: float) -> Stabilizer:
        return Passthrough()

    def failure(self) -> str | None:
        return None

    def off_plan(self, plan: Plan) -> str | None:
        return None

    def steps_taken(self, plan: Plan, t: float) -> int:
        return plan.executed(t) - 2

    def annotate(self) -> dict[str, Any]:
        return {}

    def timing(self) -> dict[str, float]:
        return {}

    def meshes(self) -> list[BodyMesh]:
        return []

    def estimation(self) -> dict[str, Any] | None:
        return None
