"""The closed loop of one run, tick by tick: IS-MPC, FAPA, the plant and the tick record.

:class:`fapa.run.Session` builds a :class:`Walk` and calls :meth:`Walk.tick`
every 10 ms (see :mod:`fapa.run` for what a tick does and how a run ends).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from fapa.adaptation import AdaptationLoop, AdaptInput
from fapa.mpc import IsMpc, LipState, MpcParams, MpcProblem, MpcResult
from fapa.plan import Plan
from fapa.planner.replan import Replanner
from fapa.robot import RobotParams
from fapa.sim.plant import Command, Plant
from fapa.swing import FootReferences
from fapa.telemetry import SoleFrame, TickRecord

if TYPE_CHECKING:
    from fapa.run import RunConfig

PUSH_WINDOW = 0.2
"""Time after a push's end over which its estimated velocity change is summed [s]."""


class Walk:
    """The closed loop of one run, tick by tick (see the module docstring)."""

    def __init__(
        self,
        config: RunConfig,
        robot: RobotParams,
        params: MpcParams,
        plan: Plan,
        plant: Plant,
        adaptation: AdaptationLoop | None,
        recorder: Any,
        keep_ticks: bool,
        on_tick: Callable[[TickRecord], None] | None,
    ) -> None:
        self.config, self.params, self.plant = config, params, plant
        self.plan = self.candidate = plan
        self.adaptation, self.recorder = adaptation, recorder
        self.keep_ticks, self.on_tick = keep_ticks, on_tick
        self.mpc = IsMpc(params, solver=config.mpc_solver)
        self.stabilizer = plant.stabilizer(params.eta, params.dt)
        com0, _ = plant.measure_com()
        self.reference = LipState(com0, np.zeros(3), plan.anchor(0).copy())
        self.feet = FootReferences(plan, robot.swing_height, robot.swing_lift)
        self.relax = not config.stops_on_infeasible
        self.outcome, self.reason = "completed", ""
        self.solve_ms: list[float] = []
        self.infeasible = 0
        self.first_infeasible: float | None = None
        self.worst_margin = math.inf
        self.split = {"mpc": 0.0, "fapa": 0.0, "plant": 0.0, "recording": 0.0}
        self.ticks: list[TickRecord] = []
        self.overrides: list[tuple[float, int, Plan]] = []
        self.adapted: range | None = None
        self.push_dv = [np.zeros(3) for _ in config.pushes]
        self.replanner: Replanner | None = None
        self._pushed = np.zeros(3)

    def tick(self, k: int, t: float) -> bool:
        """One control tick at time ``t`` [s]; False when the run ends here."""
        dt = self.params.dt
        com, vel = self.plant.measure_com()
        reference = self.stabilizer.reference(self.reference, com, vel, self._pushed)
        state = self.stabilizer.gait_state(com, vel, reference)
        t0 = time.perf_counter()
        problem = self.mpc.build(state, self.plan, t)
        self.split["mpc"] += time.perf_counter() - t0
        problem = self._adapt(k, t, state, problem)
        t0 = time.perf_counter()
        result = self.mpc.solve(problem, relax=self.relax)
        self.split["mpc"] += time.perf_counter() - t0
        self.solve_ms.append(result.solve_time * 1e3)
        if not result.found:
            self.infeasible += 1
            self.first_infeasible = t if self.first_infeasible is None else self.first_infeasible
            self.worst_margin = min(self.worst_margin, result.feasibility.margin)
        if not result.usable:
            self.outcome = "infeasible"
            self.reason = (
                f"IS-MPC QP infeasible at t={t:.2f} s (axes {', '.join(result.status)}; "
                f"margins {np.array2string(result.feasibility.margins, precision=4)} m)"
            )
            return False
        self.reference = reference.advanced(self.params.eta, result.zmp_velocity, dt)
        support = self.feet.update(self.plan, t + dt, dt)
        f = self.feet.feet
        command = Command(
            result.zmp_velocity, reference, self.reference, f["left"], f["right"], support
        )
        t1 = time.perf_counter()
        self.plant.step(command, dt)
        self.split["plant"] += time.perf_counter() - t1
        fell = self.plant.failure()
        if fell:
            self.outcome, self.reason = "fell", f"fell at t={t + dt:.2f} s: {fell}"
            return False
        # what the plant attributes to external forces over this tick: for the
        # stabilizer at the next tick, and summed over each push and the PUSH_WINDOW
        # after it (an estimator takes a while)
        self._pushed = self.plant.pushed_velocity()
        for i, p in enumerate(self.config.pushes):
            if p.t < t + dt and t < p.t_end + PUSH_WINDOW:
                self.push_dv[i] += self._pushed
        if self.recorder is not None or self.keep_ticks or self.on_tick is not None:
            t2 = time.perf_counter()
            self._record(k, t + dt, problem, result, support)
            self.split["recording"] += time.perf_counter() - t2
        return True

    def _adapt(self, k: int, t: float, state: LipState, problem: MpcProblem) -> MpcProblem:
        """Run FAPA when due; the problem on the overridden plan when it adapted."""
        fapa = self.adaptation
        if fapa is None or not fapa.due(k, problem.feasibility.margin):
            return problem
        tf = time.perf_counter()
        new_plan, res = fapa.step(AdaptInput(state, self.plan, self.candidate, t))
        self.split["fapa"] += time.perf_counter() - tf
        if self.recorder is not None:
            self.recorder.log_fapa(t, res.solve_time * 1e3, res.found, new_plan is not self.plan)
        rp = self.replanner
        stale = rp is not None and new_plan is not self.plan
        if rp is not None and (
            not res.found or (stale and rp.stale(new_plan, self.candidate, res.l))
        ):
            replanned = self._replan(t, state, new_plan, problem if new_plan is self.plan else None)
            if replanned is not None:
                return replanned
        if new_plan is self.plan:
            return problem
        self.plan = new_plan
        if self.keep_ticks:
            self.overrides.append((t, res.l, new_plan))
        self.adapted = range(res.l, res.l + len(res.subplan))
        if self.recorder is not None:
            self.recorder.log_plan(t, new_plan, new_plan.executed(t), self.adapted)
        return self.mpc.build(state, new_plan, t)

    def _replan(
        self, t: float, state: LipState, plan: Plan, problem: MpcProblem | None
    ) -> MpcProblem | None:
        """The IS-MPC problem on a new candidate from the footstep being stepped to.

        None when there is no replanner or no new candidate, or when the new
        candidate's problem is less feasible (a smaller margin of (9)) than
        ``plan``'s (``problem``, or built here): a candidate planned from the
        terrain alone must not replace a plan FAPA adapted to the state.
        """
        rp = self.replanner
        if rp is None:
            return None
        tp = time.perf_counter()
        out = rp.replan(plan, t)
        self.split["planner"] = self.split.get("planner", 0.0) + time.perf_counter() - tp
        if out is None:
            return None
        replanned = self.mpc.build(state, out[0], t)
        current = problem if problem is not None else self.mpc.build(state, plan, t)
        if replanned.feasibility.margin < current.feasibility.margin:
            rp.reject()
            return None
        self.plan = self.candidate = out[0]
        if self.keep_ticks:
            self.overrides.append((t, out[1], out[0]))
        self.adapted = None
        if self.recorder is not None:
            self.recorder.log_replan(t, out[0], out[1])
            self.recorder.log_plan(t, out[0], out[0].executed(t))
        return replanned

    def _record(
        self, k: int, t: float, problem: MpcProblem, result: MpcResult, support: str
    ) -> None:
        """The tick record: to the list, the callback and the recording."""
        com, vel = self.plant.measure_com()
        f = self.feet.feet
        rec = TickRecord(
            t=t,
            com=com,
            com_velocity=vel,
            zmp=self.reference.zmp.copy(),
            capture_point=com + vel / self.params.eta,
            box_centre=problem.point_to_world(problem.centres[0]),  # one tick ahead
            box_size=np.asarray(self.params.box),
            box_yaw=problem.yaw,
            zmp_prediction=result.zmp_prediction[::10],
            soles=tuple(
                SoleFrame(s, f[s].position.copy(), f[s].yaw, support in ("double", s))
                for s in ("left", "right")
            ),
            mpc_solve_ms=result.solve_time * 1e3,
            margins=result.feasibility.margins.copy(),
            com_reference=self.reference.com.copy(),
            **self.plant.annotate(),
        )
        if self.keep_ticks:
            self.ticks.append(rec)
        if self.on_tick is not None:
            self.on_tick(rec)
        rr = self.recorder
        if rr is None:
            return
        rr.log_tick(rec)
        for p in self.config.pushes:
            if p.overlap(t - self.params.dt, t) > 0.0:
                force = self.plant.mass * p.magnitude
                rr.log_push(t, p, com, force=force)
        if k % 10 == 0:
            rr.log_plan(t, self.plan, self.plan.executed(t - self.params.dt), self.adapted)
            rr.log_timing(t, self.candidate, self.plan)
