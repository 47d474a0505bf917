"""The footstep plans of a recording: candidate (green), replanned (blue), executed, adapted (red).

Footsteps are thin sole-sized boxes rotated by their yaw, lifted by kind so
that they stack; ``plan/moving_box`` (the IS-MPC moving box) is sent with the
ticks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from fapa.errors import InputError
from fapa.plan import Footstep, Plan
from fapa.viz.sink import RecordingSink, yaw_quaternions
from fapa.viz.style import (
    ADAPTED,
    CANDIDATE,
    EXECUTED,
    FOOTSTEP_HALF_THICKNESS,
    PLAN_LIFT,
    REPLANNED,
    Rgba,
)
from fapa.viz.timing import TimingLog


class PlanLog:
    """The candidate plan and the current plan as it is executed and adapted.

    Args:
        sink: where to log.
        timing: the timing lanes, updated with every plan.
        half_sole: half length and half width of a sole [m].
    """

    def __init__(
        self, sink: RecordingSink, timing: TimingLog, half_sole: tuple[float, float]
    ) -> None:
        self._sink = sink
        self._timing = timing
        self._half_sole = half_sole
        self.candidate: Plan | None = None
        """The candidate plan, once logged."""
        # The footsteps last drawn as executed and as adapted.
        self._executed: tuple[Footstep, ...] | None = None
        self._adapted: tuple[int, tuple[Footstep, ...]] = (0, ())

    def footsteps(
        self, steps: Sequence[Footstep], kind: str, color: Rgba, first: int = 0
    ) -> rr.Boxes3D:
        """Footsteps as thin sole-sized boxes, rotated by their yaw."""
        arr = np.array([(f.x, f.y, f.z, f.theta) for f in steps], dtype=float).reshape(-1, 4)
        hl, hw = self._half_sole
        centers = arr[:, :3].copy()
        centers[:, 2] += PLAN_LIFT[kind]
        return rr.Boxes3D(
            centers=centers,
            half_sizes=np.tile([hl, hw, FOOTSTEP_HALF_THICKNESS], (len(arr), 1)),
            quaternions=yaw_quaternions(arr[:, 3]),
            colors=color,
            fill_mode="solid",
            labels=[f"footstep {first + k}" for k in range(len(arr))],
            show_labels=False,
        )

    def log_candidate(self, plan: Plan) -> None:
        """The candidate footsteps (static) and its timing; also the current plan until changed."""
        self.candidate = plan
        self._sink.static("plan/candidate", self.footsteps(plan.steps, "candidate", CANDIDATE))
        self._timing.log_nominal(plan)
        self._timing.log(0.0, plan, plan)

    def log_replanned(self, t: float, plan: Plan, first: int) -> None:
        """A new candidate from footstep ``first`` on, replanned at time t [s] (blue)."""
        self._sink.at(t)
        steps = plan.steps[first:]
        self._sink.log("plan/replanned", self.footsteps(steps, "replanned", REPLANNED, first))

    def log(self, t: float, plan: Plan, executed: int, adapted: range | None = None) -> None:
        """The plan at time t [s]: footsteps ``[0, executed)`` grey, ``adapted`` red, the timing."""
        n = len(plan.steps)
        if not 0 <= executed <= n:
            raise InputError(f"executed={executed} outside 0..{n}")
        if adapted is not None and len(adapted) and (adapted.start < 0 or adapted[-1] >= n):
            raise InputError(f"adapted footsteps {adapted} outside 0..{n - 1}")
        # Each layer is drawn again only when its footsteps change (an override
        # replaces the plan but seldom the footsteps already taken).
        done = plan.steps[:executed]
        if done != self._executed:
            self._executed = done
            self._sink.at(t)
            if executed > 0:
                self._sink.log("plan/executed", self.footsteps(done, "executed", EXECUTED))
            else:
                self._sink.log("plan/executed", rr.Clear(recursive=False))
        first = 0 if adapted is None else adapted.start
        shown = (first, () if adapted is None else tuple(plan.steps[j] for j in adapted))
        if shown != self._adapted:
            self._sink.at(t)
            if shown[1]:
                self._sink.log("plan/adapted", self.footsteps(shown[1], "adapted", ADAPTED, first))
            else:
                self._sink.log("plan/adapted", rr.Clear(recursive=False))
            self._adapted = shown
        self._timing.log(t, self.candidate if self.candidate is not None else plan, plan)
