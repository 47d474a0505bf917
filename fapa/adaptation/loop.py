"""FAPA in the closed loop: when it runs, the plan it leaves, and its statistics."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fapa.adaptation.factory import make_fapa
from fapa.adaptation.problem import AdaptInput, AdaptResult
from fapa.adaptation.strategy import Fapa
from fapa.errors import InputError
from fapa.mpc import MpcParams
from fapa.plan import Plan
from fapa.robot import RobotParams
from fapa.world import World

log = logging.getLogger(__name__)

DEFAULT_BUDGET_MS = 50.0
"""Default wall-time budget of one FAPA run in the loop [ms]: half of the 10 Hz
period, the other half left to the ten IS-MPC ticks of the period (and to a
machine that is not always idle: the budget is wall time)."""
DEFAULT_SOFT_BUDGET_MS = 10.0
"""Default soft budget of one FAPA run [ms]: a search that holds a verified plan
ends there, one that holds none goes on to the budget, except the robust
search, which ends there either way. At the enumeration's largest push on the
benchmark's ``stones-12`` the first run after the push otherwise spent the
whole budget proving that no robust plan exists (88 NLP solves) before the
ε-margin search."""


def check_budget(budget_ms: float) -> None:
    """Refuse a budget that is not a positive number of milliseconds (``inf``: none).

    Raises:
        InputError: names the bad value.
    """
    if not budget_ms > 0.0:  # also NaN
        raise InputError(f"FAPA budget must be a positive number of ms (or inf), got {budget_ms}")


def _solve_ms(values: list[float]) -> dict[str, float]:
    """Mean, std, max, median and 95th percentile of solve times [ms], to 1e-4 ms."""
    if not values:
        return dict.fromkeys(("mean", "std", "max", "median", "p95"), 0.0)
    a = np.asarray(values)
    stats = {
        "mean": a.mean(),
        "std": a.std(),
        "max": a.max(),
        "median": np.median(a),
        "p95": np.percentile(a, 95),
    }
    return {k: round(float(v), 4) for k, v in stats.items()}


@dataclass
class AdaptationLoop:
    """FAPA in the loop: when it runs, what it did, and its statistics.

    FAPA is scheduled at 10 Hz (every ``period`` ticks) and also runs at once
    when the IS-MPC feasibility margin (eq. 9) falls below ``margin_trigger``:
    a push between two scheduled runs would otherwise leave the MPC infeasible
    for up to 100 ms. A scheduled run is skipped when the current subplan is the
    candidate's and the margin is comfortable. A failed or timed-out solve never
    stops the run: the last valid plan is kept and the failure counted.

    Each run first asks FAPA for a plan with ``robust_margin`` inside the
    feasibility region (9), and only when none exists for the paper's
    ε-margin plan: a plan on the very edge of the region leaves the next
    ticks no room for the tracking error of a full-body plant.

    Once a run has found only the ε-margin plan, the margin trigger holds
    until the next scheduled tick while the margin of the current plan stays
    ≥ 0: that plan is then feasible at this tick (eq. (9) is exact, the
    margin is the IS-MPC problem's own), and the run it would start would
    fail its robust search again and return the same assignment at nearly the
    same cost. A margin below 0 (a new push, the drift of a full-body plant)
    starts a run at once, robust search first as always: on a full-body
    plant an urgent run that went straight to the ε-margin search kept the
    plan on the edge, where the tracking error made the next ticks
    infeasible (the Talos walk on ``stairs`` with a 16 m/s² push and F-FAPA
    then fell).

    A scheduled run at a footstep whose last search found a robust plan
    (complete, or ended by a deadline with that plan), with a comfortable
    margin, only refines
    (:meth:`Fapa.refine`: the current plan's patches and the candidate's, two
    F-FAPA solves) and searches only when neither gives a plan: between a
    push and the next footstep the search would otherwise prove the same
    choice again every 100 ms. Every run below the margin trigger, and the
    first at each footstep, search all the patches. (After a search a
    deadline ended, an assignment it did not reach that would have been
    cheaper is then not taken before the next footstep or urgent run.)

    Each run has a wall-time ``budget`` and, within it, a ``soft_budget``:
    a search that holds a verified plan ends at the soft budget; without
    one, the robust search ends at ``robust_share`` of the soft budget (all
    of it by default: the robust search is a preference, the ε-margin
    search the fallback) and the ε-margin search at the budget. Half of
    the soft budget (5 ms) cut robust searches of 4 NLP solves in the
    default Talos run on a loaded machine, whose plans then stayed on the
    edge; with all of it that run is unchanged. The ε-margin search first
    solves the assignment whose robust solve came nearest to (21)
    (:mod:`fapa.adaptation.memory`). No NLP solve starts after the budget
    (nor after the soft budget once a plan is held), so a run ends at most
    one NLP solve late, with a verified plan or a counted failure. A run
    whose search a deadline cut is continued at the next tick if it found
    no plan (its searches start from what :mod:`fapa.adaptation.memory`
    kept); one that holds a verified plan leaves the next run to the
    schedule and the margin trigger, as a complete one does (continued at
    every tick, the ticks after a push each ran a search the soft budget cut
    again). Without a budget (``math.inf``) there is no soft budget either:
    both searches run to their end, as exact as
    :class:`~fapa.adaptation.branch.VFapaBranch` says.
    What the soft budget costs: the robust search cut at its share may miss
    a robust plan that exists (the ε-margin plan is used, feasible by (9)
    and verified as every plan), and a search ended at the soft budget
    returns its best verified plan so far, not a proven optimum, until a
    later run's search completes.

    Attributes:
        fapa: the strategy.
        horizon: F, the number of footsteps adapted after the current one.
        period: scheduled period in MPC ticks (10 = 10 Hz).
        margin_trigger: feasibility margin [m] below which FAPA runs at once.
        robust_margin: margin [m] inside (9) asked for first.
        budget: wall-time budget of one run [s] (``math.inf``: none).
        soft_budget: a search holding a verified plan ends this long after the
            run started [s] (at most ``budget``; none without a budget).
        robust_share: the share of the soft budget the robust search may use.
    """

    fapa: Fapa
    horizon: int
    period: int = 10
    margin_trigger: float = 1e-3
    robust_margin: float = 0.0015
    budget: float = DEFAULT_BUDGET_MS * 1e-3
    soft_budget: float = DEFAULT_SOFT_BUDGET_MS * 1e-3
    robust_share: float = 1.0
    solves: int = 0
    failures: int = 0
    adaptations: int = 0
    nlp_solves: int = 0
    solve_ms: list[float] = field(default_factory=list)
    failure_reasons: dict[str, int] = field(default_factory=dict)
    _last_tick: int = -1
    _tick: int = 0
    _differs: bool = False
    _on_edge: bool = False  # the last run found only the ε-margin plan
    _settled: int | None = None  # the footstep at which the scheduled runs refine
    _margin: float = math.inf  # the margin given to the last due()
    _unfinished: bool = False  # the last run's deadline cut its search
    _robust_fapa: tuple[Fapa, Fapa] | None = None  # fapa and its robust copy (_robust)

    @classmethod
    def create(
        cls,
        robot: RobotParams,
        world: World,
        params: MpcParams,
        mode: str,
        solver: str,
        plan: Plan,
        budget_ms: float = DEFAULT_BUDGET_MS,
    ) -> AdaptationLoop:
        """Build FAPA for a run, with every NLP the plan can need built before it starts.

        Args:
            budget_ms: wall-time budget of one FAPA run [ms] (``inf``: none).

        Raises:
            InputError: an unknown mode or solver, or a budget not > 0.
        """
        check_budget(budget_ms)
        fapa = make_fapa(robot, world, params, mode=mode, solver=solver)
        fapa.prepare(plan)
        return cls(fapa=fapa, horizon=fapa.params.horizon, budget=budget_ms * 1e-3)

    def due(self, tick: int, margin: float) -> bool:
        """Whether FAPA runs at this tick."""
        self._tick, self._margin = tick, margin
        scheduled = tick % self.period == 0
        if self._unfinished:  # the last run's deadline cut it: continue
            return tick != self._last_tick
        if margin < self.margin_trigger:
            held = self._on_edge and margin >= 0.0 and not scheduled
            return tick != self._last_tick and not held
        return scheduled and (self._differs or margin < 5 * self.margin_trigger)

    def step(self, at: AdaptInput) -> tuple[Plan, AdaptResult]:
        """Run FAPA; the plan to use (overridden when adapted) and the result."""
        plan, candidate, t = at.plan, at.candidate, at.t
        self._last_tick = self._tick
        t0 = time.perf_counter()
        end = t0 + self.budget if math.isfinite(self.budget) else math.inf
        robust = self._robust()
        l = plan.phase_at(t).step
        res, solve_time, nlp = None, 0.0, 0
        scheduled = self._tick % self.period == 0
        if scheduled and self._settled == l and self._margin >= self.margin_trigger:
            res = robust.refine(at, deadline=end)
            solve_time, nlp = res.solve_time, res.solves
        if res is None or not res.found:
            res, more_time, more = self._search(robust, at, t0)
            solve_time, nlp = solve_time + more_time, nlp + more
            # settled: a complete search at this footstep found a robust plan
            settled = res.found and not self._on_edge
            self._settled = l if settled else None
        self._unfinished = not res.complete and not res.found
        self.solves += 1
        self.nlp_solves += nlp
        self.solve_ms.append(solve_time * 1e3)
        new = plan
        if not res.found:
            self.failures += 1
            self.failure_reasons[res.status] = self.failure_reasons.get(res.status, 0) + 1
            log.info("FAPA failed at t=%.2f s: %s", t, res.status)
        elif res.adapted:
            new = plan.override(res.l, res.subplan)
            self.adaptations += 1
        l = res.l
        self._differs = new.subplan(l, self.horizon) != candidate.subplan(l, self.horizon)
        return new, res

    def _robust(self) -> Fapa:
        """The strategy asking for the robust margin (made once: a copy sharing the NLPs)."""
        margin = max(self.robust_margin, self.fapa.params.margin)
        made = self._robust_fapa
        if made is None or made[0] is not self.fapa or made[1].params.margin != margin:
            made = self._robust_fapa = (self.fapa, self.fapa.with_margin(margin))
        return made[1]

    def _search(self, robust: Fapa, at: AdaptInput, t0: float) -> tuple[AdaptResult, float, int]:
        """The searches of a run: the robust one, then if it found nothing the ε-margin one;
        the result, their time [s] and NLP solves."""
        end = soft = robust_end = math.inf
        if math.isfinite(self.budget):
            end = t0 + self.budget
            soft = t0 + min(self.soft_budget, self.budget)
            robust_end = t0 + self.robust_share * (soft - t0)
        res = robust.adapt(at, deadline=robust_end, soft_deadline=soft)
        solve_time, nlp = res.solve_time, res.solves
        self._on_edge = not res.found
        if not res.found:
            res = self.fapa.adapt(at, deadline=end, soft_deadline=soft)
            solve_time += res.solve_time
            nlp += res.solves
        return res, solve_time, nlp

    def summary(self) -> dict[str, Any]:
        """The ``fapa`` block of the run summary."""
        return {
            "mode": self.fapa.mode,
            "solver": self.fapa.solver,
            "solves": self.solves,
            "failures": self.failures,
            "failure_reasons": dict(self.failure_reasons),
            "adaptations": self.adaptations,
            "nlp_solves": self.nlp_solves,
            "budget_ms": self.budget * 1e3,
            "solve_ms": _solve_ms(self.solve_ms),
        }
