"""Pushed states on nominal IS-MPC walks, and an independent IS-MPC feasibility check."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import proxsuite
from helpers import nominal_states

from fapa.adaptation import AdaptInput, AdaptResult
from fapa.mpc import LipState, MpcParams, build_problem, hessian, stability_row
from fapa.plan import Plan

TOL = 1e-6

_NOMINAL: dict[str, list[tuple[float, LipState]]] = {}


def nominal(scene: str, plan: Plan, params: MpcParams) -> list[tuple[float, LipState]]:
    """States of a nominal IS-MPC walk along the plan, every tick (cached)."""
    if scene not in _NOMINAL:
        _NOMINAL[scene] = nominal_states(plan, params)
    return _NOMINAL[scene]


@dataclass
class Case:
    """A pushed state on a plan (the current plan may already be adapted)."""

    scene: str
    t: float
    state: LipState
    plan: Plan
    candidate: Plan
    kick: float

    @property
    def at(self) -> AdaptInput:
        """The adaptation's input at this state."""
        return AdaptInput(self.state, self.plan, self.candidate, self.t)


def kicked(rng, scene, scenes, params, vmax=0.3, t_lo=1.0, t_hi=None) -> Case:
    """A nominal state with a CoM velocity kick in a random horizontal direction."""
    _, plan = scenes[scene]
    traj = nominal(scene, plan, params)
    hi = len(traj) if t_hi is None else int(t_hi / params.dt)
    t, st = traj[int(rng.integers(int(t_lo / params.dt), hi))]
    ang = rng.uniform(0.0, 2.0 * math.pi)
    mag = rng.uniform(0.0, vmax)
    dv = mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    return Case(scene, t, LipState(st.com, st.com_velocity + dv, st.zmp), plan, plan, mag)


def later(rng, case: Case, res: AdaptResult, scenes, params: MpcParams) -> Case | None:
    """A new kick 0.05–0.5 s later on the nominal walk, the plan overridden with ``res``."""
    plan = case.plan.override(res.l, res.subplan)
    _, nominal_plan = scenes[case.scene]
    traj = nominal(case.scene, nominal_plan, params)
    k = round(case.t / params.dt) + int(rng.integers(5, 50))
    if k >= len(traj) - 50:
        return None
    t, st = traj[k]
    ang = rng.uniform(0.0, 2.0 * math.pi)
    mag = rng.uniform(0.0, 0.2)
    dv = mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    return Case(
        case.scene, t, LipState(st.com, st.com_velocity + dv, st.zmp), plan, case.candidate, mag
    )


def proxsuite_feasible(state: LipState, plan: Plan, t: float, params: MpcParams) -> bool:
    """Whether proxsuite (fresh solvers, tight tolerance) solves the 3 axis QPs of IS-MPC at t."""
    problem = build_problem(state, plan, t, params)
    row = stability_row(params)
    h = hessian(params)
    a = row.w[None, :] / np.linalg.norm(row.w)
    for i in range(3):
        qp = proxsuite.proxqp.dense.QP(params.C, 1, 0, True)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = 1000
        qp.settings.verbose = False
        b = np.array([problem.rhs[i] / np.linalg.norm(row.w)])
        lo, hi = problem.lower[:, i], problem.upper[:, i]
        qp.init(h, problem.gradient[:, i], a, b, None, None, None, lo, hi)
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return False
        x = np.asarray(qp.results.x)
        if np.any(x < lo - 1e-7) or np.any(x > hi + 1e-7) or abs(a @ x - b)[0] > 1e-7:
            return False
    return True


def values(steps) -> np.ndarray:
    return np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in steps])
