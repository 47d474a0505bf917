"""FAPA's parameters, one adaptation's input, its problem data and its result."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from fapa.mpc import LipState
from fapa.plan import Footstep, Plan

FIELDS = ("x", "y", "z", "theta", "t_ds", "t_ss")
"""The adapted components of a footstep, in the order of the decision vector."""

X, Y, Z, TH, DS, SS = range(6)
"""Indices of :data:`FIELDS`."""


def footstep_values(steps: tuple[Footstep, ...] | list[Footstep]) -> np.ndarray:
    """(n, 6) values of footsteps in the order of :data:`FIELDS`."""
    return np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in steps])


@dataclass(frozen=True)
class FapaParams:
    """Parameters of FAPA (the paper's values by default).

    The kinematic (12) and timing (13) bounds are the robot's
    (:class:`fapa.robot.GaitBounds`).

    Attributes:
        horizon: F, the number of footsteps adapted after the current one.
        t_change: closer than this to the end of the current step the next
            footstep is fixed, eq. (20) [s].
        w_x: weight of the x deviation [1/m²].
        w_y: weight of the y deviation [1/m²].
        w_z: weight of the z deviation [1/m²].
        w_theta: weight of the yaw deviation [1/rad²].
        w_ds: weight of the double-support duration deviation [1/s²].
        w_ss: weight of the single-support duration deviation [1/s²].
        w_b: weight of a patch change, V-FAPA (each changed footstep costs 2 w_b).
        big_m: M of the big-M constraints (17) of the bonmin formulation [m].
        margin: ε, safety margin inside the feasibility interval (21) [m].
        elastic_weight: ρ, weight of the elastic slacks of (21) and (12)/(14)
            [1/m]: the NLP minimizes cost + ρ Σ slack, so that an infeasible
            adaptation ends at its least violation instead of a solver failure;
            a solution is accepted only with no violation (see
            :mod:`fapa.adaptation.solve`).
        max_time: wall-time limit of one adaptation [s] (None: no limit). The
            V-FAPA enumeration then returns the best verified plan found so far.
        max_iter: iteration limit of the NLP solvers.
    """

    horizon: int = 3
    t_change: float = 0.1
    w_x: float = 1.0
    w_y: float = 1.0
    w_z: float = 1.0
    w_theta: float = 1.0
    w_ds: float = 1.0
    w_ss: float = 1.0
    w_b: float = 0.01
    big_m: float = 100.0
    margin: float = 1e-5
    elastic_weight: float = 100.0
    max_time: float | None = None
    max_iter: int = 50

    @property
    def weights(self) -> np.ndarray:
        """(6,) weights in the order of :data:`FIELDS`."""
        return np.array([self.w_x, self.w_y, self.w_z, self.w_theta, self.w_ds, self.w_ss])


@dataclass(frozen=True, eq=False)
class AdaptInput:
    """What one adaptation at t_k starts from.

    Attributes:
        state: measured LIP state (world frame).
        plan: the current plan (after previous overrides).
        candidate: the candidate plan (same footstep count and sides).
        t: time t_k [s].
    """

    state: LipState
    plan: Plan
    candidate: Plan
    t: float


@dataclass(frozen=True, eq=False)
class FapaProblem:
    """One adaptation's NLP data (see :meth:`fapa.adaptation.Fapa.build`).

    Arrays follow the decision vector: component ``c`` (index in
    :data:`FIELDS`) of subplan footstep ``i`` is entry ``c * n + i``.

    Attributes:
        t: time t_k [s].
        l: current footstep.
        n: subplan size F' + 1.
        tail: number of later footsteps inside the NLP's preview.
        state: the LIP state (world frame).
        plan: the current plan.
        current: (n, 6) current values of the subplan.
        candidate: (n, 6) candidate values of the subplan.
        lbx: lower bounds of the decision vector.
        ubx: upper bounds of the decision vector.
        x0: initial guess.
        values: parameter values by name.
        patches: patch of each footstep 1 .. n-1 of the subplan.
        candidate_patches: patch of each candidate footstep 1 .. n-1.
        fixed: (n-1,) footstep i+1 is fixed by (20).
        in_double_support: t_k is in the double support of step l.
    """

    t: float
    l: int
    n: int
    tail: int
    state: LipState
    plan: Plan
    current: np.ndarray
    candidate: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray
    values: dict[str, np.ndarray]
    patches: tuple[int, ...]
    candidate_patches: tuple[int, ...]
    fixed: tuple[bool, ...]
    in_double_support: bool

    @property
    def fixed_entries(self) -> tuple[int, ...]:
        """Entries of the decision vector fixed by their bounds (lbx = ubx)."""
        return tuple(int(k) for k in np.flatnonzero(self.lbx == self.ubx))

    @property
    def changes(self) -> int:
        """Number of footsteps assigned to a patch other than their candidate's."""
        return sum(a != b for a, b in zip(self.patches, self.candidate_patches, strict=True))

    @property
    def current_subplan(self) -> tuple[Footstep, ...]:
        """Footsteps l .. l+F' of the current plan."""
        return self.plan.steps[self.l : self.l + self.n]


@dataclass(frozen=True, eq=False)
class AdaptResult:
    """Outcome of one adaptation.

    Attributes:
        found: a subplan that makes the IS-MPC QP at t_k feasible was found
            and verified; False on any solver failure.
        l: index of the current footstep, the first of the subplan.
        subplan: footsteps l .. l+F' (F' ≤ F at the plan's end): the adapted
            ones if found, else the current plan's.
        cost: the cost of the adapted subplan (NaN if not found).
        solve_time: wall time of the whole adaptation [s].
        status: what happened (solver return status, or why it failed).
        patches: patch index of each footstep l+1 .. l+F' in the result.
        adapted: the subplan differs from the current plan's.
        solves: number of NLP / MINLP solves.
        margin: smallest feasibility margin of eq. (9) of the IS-MPC problem
            built from the overridden plan [m] (NaN if not found).
        x: the full (6n,) decision vector of the last NLP solve, found or
            not (None without one): where a later solve of the same
            assignment can start.
        escalated: that solve used the larger elastic weight of a retry
            (:data:`fapa.adaptation.solve.ESCALATE_FACTOR` times ρ).
        complete: the search ended before its deadline (a plan found after
            the deadline cut it is verified, but a better one may exist).
        gap: when not found because the last NLP solve, with (12)/(14)
            satisfied, violated (21): its least violation of (21) [m] (NaN
            otherwise). How far the assignment is from a plan at this margin.
    """

    found: bool
    l: int
    subplan: tuple[Footstep, ...]
    cost: float
    solve_time: float
    status: str
    patches: tuple[int, ...]
    adapted: bool
    solves: int
    margin: float = math.nan
    x: np.ndarray | None = None
    escalated: bool = False
    complete: bool = True
    gap: float = math.nan

    @classmethod
    def failure(cls, problem: FapaProblem, status: str, solves: int, t0: float) -> AdaptResult:
        """No plan: the current subplan, with why (``t0``: start, ``time.perf_counter()`` [s])."""
        return cls(
            found=False,
            l=problem.l,
            subplan=problem.current_subplan,
            cost=math.nan,
            solve_time=time.perf_counter() - t0,
            status=status,
            patches=problem.patches,
            adapted=False,
            solves=solves,
        )
