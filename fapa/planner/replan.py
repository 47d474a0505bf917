"""On-line replanning: a new candidate from the footsteps placed so far to the scene's goal.

The paper names it as future work: when FAPA finds no feasible adaptation,
or the executed plan strays from the candidate (V-FAPA moved a footstep onto
another patch), the footstep planner plans again from the current support
foot and the footstep it is stepping to, and the new candidate replaces the
rest of the plan (a plan override). The search runs in the loop with a time
limit within the 10 Hz budget; a search that fails keeps the plan as it is.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fapa.errors import InputError, PlanError
from fapa.plan import Plan, validate_plan
from fapa.planner.params import Pose
from fapa.planner.search import FootstepPlanner


@dataclass(frozen=True)
class ReplanParams:
    """When and how fast to replan.

    Attributes:
        deviation: a footstep of the plan this far from the candidate's (horizontally)
            makes the rest of the candidate stale [m].
        time_limit: wall time a replanning search may take [s].
        cooldown: least time between two replans [s].
    """

    deviation: float = 0.05
    time_limit: float = 0.05
    cooldown: float = 0.5

    def __post_init__(self) -> None:
        if not self.time_limit > 0.0:  # also NaN
            raise InputError(
                f"replanning time limit must be positive [s] (or inf), got {self.time_limit}"
            )


@dataclass
class Replanner:
    """Replans a run's candidate toward its goal (see the module docstring).

    Attributes:
        planner: the footstep planner of the world and robot.
        goal: the goal of the scene.
        via: the via points not yet passed (all of them: they are not tracked).
        params: triggers and budget.
    """

    planner: FootstepPlanner
    goal: Pose
    via: Sequence[Pose] = ()
    params: ReplanParams = field(default_factory=ReplanParams)
    replans: int = 0
    failures: int = 0
    rejected: int = 0
    solve_ms: list[float] = field(default_factory=list)
    _last: float = -np.inf

    def stale(self, plan: Plan, candidate: Plan, first: int) -> bool:
        """Whether footsteps from ``first`` on have strayed from the candidate's."""
        n = min(len(plan.steps), len(candidate.steps))
        for j in range(first, n):
            a, b = plan.steps[j], candidate.steps[j]
            if float(np.hypot(a.x - b.x, a.y - b.y)) > self.params.deviation:
                return True
        return False

    def replan(self, plan: Plan, t: float) -> tuple[Plan, int] | None:
        """The plan with a new continuation from the footstep being stepped to, or None.

        Returns:
            (the new plan, the index of its first replanned footstep), or None when
            in cooldown, at the end of the plan, or when no plan was found in time.
        """
        if t - self._last < self.params.cooldown:
            return None
        j = plan.phase_at(t).step
        if j + 2 >= len(plan.steps):
            return None
        self._last = t
        t0 = time.perf_counter()
        feet = (plan.steps[j], plan.steps[j + 1])
        try:
            rest = self.planner.continue_from(feet, self.goal, self.params.time_limit, self.via)
            new = Plan((*plan.steps[: j + 2], *rest), plan.t_init)
            validate_plan(new, self.planner.world, self.planner.robot)
        except PlanError:
            self.failures += 1
            return None
        finally:
            self.solve_ms.append(1e3 * (time.perf_counter() - t0))
        self.replans += 1
        return new, j + 2

    def reject(self) -> None:
        """The last replanned plan was not taken (less feasible than the plan in use)."""
        self.replans -= 1
        self.rejected += 1

    def summary(self) -> dict[str, object]:
        """The ``planner`` block of the run summary."""
        ms = np.asarray(self.solve_ms) if self.solve_ms else np.zeros(1)
        return {
            "replans": self.replans,
            "failures": self.failures,
            "rejected": self.rejected,
            "solve_ms": {"mean": round(float(ms.mean()), 3), "max": round(float(ms.max()), 3)},
        }
