"""The interface of the FAPA strategies, and the F-FAPA solve they all build on.

A strategy (F-FAPA, V-FAPA by enumeration, V-FAPA by bonmin; made by
:func:`fapa.adaptation.make_fapa`) adapts the subplan at t_k through
:meth:`Fapa.adapt`, or only re-optimizes it on the current plan's patches or the
candidate's through :meth:`Fapa.refine`; :meth:`Fapa.solve` solves the F-FAPA NLP of one patch
assignment with the strategy's NLP solvers, in order, each with its retries:
a small least violation again with a larger elastic weight, a solution the
exact check of (9) rejects again with (21) tightened by the deficit.

A deadline (``time.perf_counter()`` [s]) given to :meth:`Fapa.adapt` bounds
the adaptation: no NLP solve starts after it, so the adaptation ends at most
one NLP solve (and the check of its solution) late, with a verified plan or
a recorded failure. A search of several assignments also takes a soft
deadline, which replaces the deadline once the search holds a verified plan
(earlier: a plan in hand ends the search sooner; later: a search that must
leave time to a fallback while it has no plan may go on once it has one).
A search ended by either returns its best verified plan, not ``complete``;
the later of the two bounds the start of every NLP solve.
"""

from __future__ import annotations

import abc
import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import ClassVar

import numpy as np

from fapa.adaptation import solve as nlp_solve
from fapa.adaptation.build import ProblemBuilder, nlp_sizes
from fapa.adaptation.check import Checker
from fapa.adaptation.geometry import Geometry
from fapa.adaptation.names import Formulation, Mode, NlpSolver
from fapa.adaptation.problem import (
    AdaptInput,
    AdaptResult,
    FapaParams,
    FapaProblem,
    footstep_values,
)
from fapa.adaptation.solvers import NlpLibrary
from fapa.adaptation.transition import SumWeights
from fapa.errors import InputError
from fapa.mpc import MpcParams
from fapa.plan import Footstep, Plan
from fapa.robot import RobotParams
from fapa.world import World

BUDGET_SPENT = "budget spent"
"""In a status: the deadline came before the next NLP solve."""
NOT_BETTER = "no better than the incumbent"
"""In a status: the NLP's solution costs at least the given cutoff (left unchecked)."""


@dataclass(frozen=True)
class _Try:
    """One NLP solver's attempt at a problem: its status and, if verified, the plan."""

    status: str
    solves: int
    steps: tuple[Footstep, ...] | None = None
    margins: np.ndarray | None = None
    final: bool = False  # the problem is infeasible: no other solver is tried
    x: np.ndarray | None = None  # the last NLP solve's decision vector
    escalated: bool = False  # ... made with the larger elastic weight
    cut: bool = False  # the deadline came before the next NLP solve
    gap: float = math.nan  # the least violation of (21) when (12)/(14) held [m]


class Fapa(abc.ABC):
    """A FAPA strategy for one robot, world and IS-MPC parametrization.

    Args:
        robot: gait parameters (kinematic region, bounds (12)–(13)).
        world: the patches.
        mpc_params: the IS-MPC parameters (δ, horizons, η, box).
        solver: the solver name it was made for (:data:`fapa.adaptation.SOLVERS`).
        attempts: the NLP solvers of :meth:`solve`, in order.
        params: FAPA parameters. The weights, big-M and solver limits are
            built into the NLPs and solvers; the rest, the margin ε included
            (see :meth:`with_margin`), is read at every call.

    Raises:
        InputError: a horizon below 1.
    """

    mode: ClassVar[Mode]
    free_heights: ClassVar[bool] = False
    """The heights are variables of the NLP (big-M (17)), not fixed by the patch."""

    def __init__(
        self,
        robot: RobotParams,
        world: World,
        mpc_params: MpcParams,
        solver: str,
        attempts: tuple[NlpSolver, ...],
        params: FapaParams | None = None,
    ) -> None:
        self.robot = robot
        self.world = world
        self.mpc_params = mpc_params
        self.solver = solver
        self.attempts = attempts
        self.params = params if params is not None else FapaParams()
        if self.params.horizon < 1:
            raise InputError(f"FAPA horizon must be >= 1, got {self.params.horizon}")
        self.geometry = Geometry(robot, world)
        self.sums = SumWeights.of(mpc_params)
        self.builder = ProblemBuilder(self.geometry, mpc_params)
        self.nlps = NlpLibrary(self.geometry, robot.bounds, self.sums, self.params)
        self.checker = Checker(self.geometry, mpc_params)
        self._half = 0.5 * np.asarray(mpc_params.box, dtype=float)

    # ------------------------------------------------------------------ interface

    def adapt(
        self, at: AdaptInput, deadline: float = math.inf, soft_deadline: float | None = None
    ) -> AdaptResult:
        """Adapt the subplan at t_k; never raises on solver failure.

        Args:
            at: the measured state, the current and candidate plans, and t_k.
            deadline: no NLP solve starts after this ``time.perf_counter()`` [s]
                while no verified plan is held (nor after it at all without
                ``soft_deadline``).
            soft_deadline: once a search of several assignments holds a
                verified plan, this ``time.perf_counter()`` [s] replaces
                ``deadline`` (default: ``deadline``). A strategy that solves one
                assignment ignores it.

        Raises:
            PlanError: the plans do not match.
        """
        return self._timed(partial(self._adapt, soft_deadline=soft_deadline), at, deadline)

    def refine(self, at: AdaptInput, deadline: float = math.inf) -> AdaptResult:
        """Adapt the subplan at t_k on the current plan's patches or the candidate's;
        never raises on solver failure.

        The F-FAPA solves of those (at most) two assignments (:meth:`solve`,
        verified by the independent check as every plan), the cheaper one: the
        continuous re-optimization of the plan a search chose, or the return
        to the candidate's patches, without a search over the others.
        Arguments as for :meth:`adapt`.

        Raises:
            PlanError: the plans do not match.
        """
        return self._timed(self._refine, at, deadline)

    def _timed(
        self,
        search: Callable[[FapaProblem, float, float], AdaptResult],
        at: AdaptInput,
        deadline: float,
    ) -> AdaptResult:
        """``search`` of the problem built ``at``; its solve time counts the build [s]."""
        t0 = time.perf_counter()
        res = search(self.build(at), t0, deadline)
        return replace(res, solve_time=time.perf_counter() - t0)

    def _refine(self, problem: FapaProblem, t0: float, deadline: float) -> AdaptResult:
        """:meth:`refine` of ``problem`` (built on the candidate's patches)."""
        current = self.current_patches(problem)
        best = None
        solves, done = 0, True
        for combo in dict.fromkeys((current, problem.patches)):
            sub = problem if combo == problem.patches else self.with_patches(problem, combo)
            cutoff = math.inf if best is None else best.cost
            res = self.solve(sub, deadline, cutoff)
            solves, done = solves + res.solves, done and res.complete
            if res.found and (best is None or res.cost < best.cost):
                best = res
        return replace(res if best is None else best, solves=solves, complete=done)

    def current_patches(self, problem: FapaProblem) -> tuple[int, ...]:
        """The patches the current plan puts footsteps l+1 .. l+F' on."""
        return tuple(self.geometry.patch_of(f) for f in problem.current_subplan[1:])

    @abc.abstractmethod
    def _adapt(
        self,
        problem: FapaProblem,
        t0: float,
        deadline: float,
        soft_deadline: float | None = None,
    ) -> AdaptResult:
        """The strategy: a result for ``problem`` (``t0``: start of the adaptation,
        ``deadline``: no NLP solve after it, ``soft_deadline``: the deadline instead
        once a verified plan is held (None: ``deadline``), all
        ``time.perf_counter()`` [s])."""

    def with_margin(self, margin: float) -> Fapa:
        """The same strategy asking for ``margin`` [m] inside (21); it shares the NLPs built."""
        out = copy.copy(self)
        out.params = replace(self.params, margin=margin)
        return out

    def prepare(self, plan: Plan) -> int:
        """Build ahead of time every NLP an adaptation along ``plan`` can need.

        Otherwise each is built on first use (tens of milliseconds each).

        Returns:
            The number of NLPs built.
        """
        sizes = nlp_sizes(plan, self.robot.bounds, self.mpc_params, self.params.horizon)
        for n, tail in sorted(sizes):
            for form, name in self.nlp_solvers:
                self.nlps.solver(self.nlps.nlp(n, tail, form), name)
        return len(sizes) * len({form for form, _ in self.nlp_solvers})

    @property
    def nlp_solvers(self) -> tuple[tuple[Formulation, NlpSolver], ...]:
        """The (formulation, NLP solver) pairs the strategy uses."""
        return tuple(("fixed", name) for name in self.attempts)

    def build(self, at: AdaptInput, patches: Sequence[int] | None = None) -> FapaProblem:
        """The NLP data of the adaptation ``at`` (no solve).

        Args:
            at: the measured state, the current and candidate plans, and t_k.
            patches: patch of each footstep l+1 .. l+F' (default: the patches of
                the candidate footsteps; a footstep fixed by (20) keeps its own).

        Raises:
            PlanError: the plans do not match.
        """
        return self.builder.build(at, self.params, self.free_heights, patches)

    def with_patches(self, problem: FapaProblem, patches: Sequence[int]) -> FapaProblem:
        """The same adaptation with footsteps l+1 .. l+F' assigned to other patches."""
        return self.builder.with_patches(problem, patches)

    def check(
        self, problem: FapaProblem, subplan: Sequence[Footstep]
    ) -> tuple[str, np.ndarray | None]:
        """Verify an adapted subplan independently of the NLP (:meth:`Checker.check`)."""
        return self.checker.check(problem, subplan)

    def cost(self, problem: FapaProblem, steps: Sequence[Footstep]) -> float:
        """The cost of an adapted subplan: the weighted squared deviation from the candidate."""
        return self.value_cost(problem, footstep_values(list(steps)))

    def value_cost(self, problem: FapaProblem, values: np.ndarray) -> float:
        """:meth:`cost` of a subplan's (n, 6) values (:func:`~fapa.adaptation.solve.values_of`
        of a decision vector: no footsteps made)."""
        return float(np.sum(self.params.weights * (values - problem.candidate) ** 2))

    # ------------------------------------------------------------------ F-FAPA solve

    def solve(
        self,
        problem: FapaProblem,
        deadline: float = math.inf,
        cutoff: float = math.inf,
        escalated: bool = False,
    ) -> AdaptResult:
        """Solve the F-FAPA problem of the patches of ``problem``; never raises on solver failure.

        Each solver of :attr:`attempts` in turn until one gives a verified plan
        or shows the problem infeasible (``found=False`` with the reason). No
        NLP solve starts after ``deadline`` (``time.perf_counter()`` [s]).
        A solution whose cost (:meth:`cost`) is at least ``cutoff`` ends the
        solve unchecked, with ``found=False`` and :data:`NOT_BETTER` in the
        status: checking it, or tightening (21) (which shrinks the feasible
        set), could not give a plan below the cutoff. ``escalated``: start
        with the elastic weight a barely infeasible solve is retried with
        (where the last solve of this assignment ended, when it started from
        the last solution: the retry's answer without the first solve).
        """
        t0 = time.perf_counter()
        impossible = self.geometry.unreachable(problem)
        if impossible:
            return AdaptResult.failure(problem, f"infeasible: {impossible}", 0, t0)
        solves = 0
        statuses: list[str] = []
        x, last, gap = None, False, math.nan
        for name in self.attempts:
            attempt = self._attempt(problem, name, deadline, cutoff, escalated)
            solves += attempt.solves
            statuses.append(attempt.status)
            if attempt.x is not None:
                x, last, gap = attempt.x, attempt.escalated, attempt.gap
            if attempt.steps is not None:
                res = self.verified(
                    problem, attempt.steps, attempt.margins, "; ".join(statuses), solves, t0
                )
                return replace(res, x=x, escalated=last)
            if attempt.final:
                break
        failure = AdaptResult.failure(problem, "; ".join(statuses), solves, t0)
        return replace(failure, x=x, escalated=last, complete=not attempt.cut, gap=gap)

    def _bound(self, tighten: np.ndarray) -> np.ndarray:
        """The bound of (21) per axis: W d/2 − ε − ``tighten`` [m]."""
        return self.sums.total * self._half - self.params.margin - tighten

    def _attempt(
        self,
        problem: FapaProblem,
        name: NlpSolver,
        deadline: float,
        cutoff: float = math.inf,
        escalated: bool = False,
    ) -> _Try:
        """One NLP solver on ``problem``, with its retries; none starts after ``deadline``."""
        if time.perf_counter() >= deadline:
            return _Try(BUDGET_SPENT, 0, final=True, cut=True)
        rho = self.params.elastic_weight * (nlp_solve.ESCALATE_FACTOR if escalated else 1.0)
        run = nlp_solve.run_nlp(self.nlps, problem, name, rho, self._bound(np.zeros(3)))
        solves = 1
        violation = nlp_solve.violation(run.slack, self.params.margin)
        if not escalated and run.success and 0.0 < violation < nlp_solve.ESCALATE:
            if time.perf_counter() >= deadline:
                msg = f"{name}: {run.status}; {BUDGET_SPENT}"
                return _Try(msg, solves, final=True, x=run.x, cut=True)
            # Barely infeasible: a multiplier may exceed ρ. Retry with a
            # much larger weight from there.
            rho *= nlp_solve.ESCALATE_FACTOR
            run = nlp_solve.run_nlp(self.nlps, problem, name, rho, self._bound(np.zeros(3)), run.x)
            solves += 1
            violation = nlp_solve.violation(run.slack, self.params.margin)
        status = f"{name}: {run.status}"
        high = rho > self.params.elastic_weight
        if not run.success:
            return _Try(status, solves, x=run.x, escalated=high)  # the next solver, if any
        if violation > 0.0:
            which = "(21)" if np.argmax(run.slack) < 3 else "(12)/(14)"
            status += f"; infeasible: least violation {violation:.2e} m, largest on {which}"
            geometric = float(np.max(run.slack[3:], initial=0.0)) > nlp_solve.GEO_TOL
            gap = math.nan if geometric else float(np.max(run.slack[:3]))
            return _Try(status, solves, final=True, x=run.x, escalated=high, gap=gap)
        if math.isfinite(cutoff):
            cost = self.value_cost(problem, nlp_solve.values_of(problem, run.x))
            if cost >= cutoff - 1e-12:
                msg = f"{status}; cost {cost:.5f}: {NOT_BETTER}"
                return _Try(msg, solves, final=True, x=run.x, escalated=high)
        return replace(
            self._retighten(problem, name, rho, run, status, solves, deadline), escalated=high
        )

    def _retighten(
        self,
        problem: FapaProblem,
        name: NlpSolver,
        rho: float,
        run: nlp_solve.NlpRun,
        status: str,
        solves: int,
        deadline: float,
    ) -> _Try:
        """Check a solution; while only (9) fails, re-solve with (21) tightened by its deficit."""
        tighten = np.zeros(3)
        x = run.x
        for k in range(nlp_solve.RETIGHTEN + 1):
            steps = nlp_solve.subplan_of(problem, x)
            why, margins = self.check(problem, steps)
            if not why:
                if k:
                    status += f"; (21) tightened by {np.max(tighten):.1e} m"
                return _Try(status, solves, steps, margins, x=x)
            if margins is None or k == nlp_solve.RETIGHTEN:
                break  # not the feasibility margin (no tightening helps), or given up
            if time.perf_counter() >= deadline:
                msg = f"{status}; rejected: {why}; {BUDGET_SPENT}"
                return _Try(msg, solves, final=True, x=x, cut=True)
            # The smooth form of (21) was optimistic by this much: tighten.
            tighten = tighten + np.maximum(-margins, 0.0) + nlp_solve.RETIGHTEN_EXTRA
            run = nlp_solve.run_nlp(self.nlps, problem, name, rho, self._bound(tighten), x)
            x = run.x
            solves += 1
            violation = nlp_solve.violation(run.slack, self.params.margin)
            if not run.success or violation > 0.0:
                why = f"{run.status} after tightening (violation {violation:.2e} m)"
                break
        return _Try(f"{status}; rejected: {why}", solves, x=x)

    def verified(
        self,
        problem: FapaProblem,
        steps: tuple[Footstep, ...],
        margins: np.ndarray | None,
        status: str,
        solves: int,
        t0: float,
    ) -> AdaptResult:
        """The result of a verified subplan (``t0``: start, ``time.perf_counter()`` [s])."""
        adapted = bool(
            np.max(np.abs(footstep_values(steps) - problem.current)) > nlp_solve.SAME_TOL
        )
        return AdaptResult(
            found=True,
            l=problem.l,
            subplan=steps,
            cost=self.cost(problem, steps),
            solve_time=time.perf_counter() - t0,
            status=status,
            patches=problem.patches,
            adapted=adapted,
            solves=solves,
            margin=math.nan if margins is None else float(np.min(margins)),
        )
