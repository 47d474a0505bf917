"""FAPA in the closed loop: when it runs, the plan it leaves, and its statistics."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fapa.adaptation.factory import make_fapa
from fapa.adaptation.problem import AdaptResult
from fapa.adaptation.strategy import Fapa
from fapa.mpc import LipState, MpcParams
from fapa.plan import Plan
from fapa.robot import RobotParams
from fapa.world import World

log = logging.getLogger(__name__)


def _solve_ms(values: list[float]) -> dict[str, float]:
    """Mean, std, max and median of solve times [ms], to 1e-4 ms (zeros when none)."""
    if not values:
        return dict.fromkeys(("mean", "std", "max", "median"), 0.0)
    a = np.asarray(values)
    stats = {"mean": a.mean(), "std": a.std(), "max": a.max(), "median": np.median(a)}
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
    ticks no room for the tracking error of a full-body plant, and keeps FAPA
    running at every tick.

    Attributes:
        fapa: the strategy.
        horizon: F, the number of footsteps adapted after the current one.
        period: scheduled period in MPC ticks (10 = 10 Hz).
        margin_trigger: feasibility margin [m] below which FAPA runs at once.
        robust_margin: margin [m] inside (9) asked for first.
    """

    fapa: Fapa
    horizon: int
    period: int = 10
    margin_trigger: float = 1e-3
    robust_margin: float = 0.0015
    solves: int = 0
    failures: int = 0
    adaptations: int = 0
    nlp_solves: int = 0
    solve_ms: list[float] = field(default_factory=list)
    failure_reasons: dict[str, int] = field(default_factory=dict)
    _last_tick: int = -1
    _tick: int = 0
    _differs: bool = False

    @classmethod
    def create(
        cls,
        robot: RobotParams,
        world: World,
        params: MpcParams,
        mode: str,
        solver: str,
        plan: Plan,
    ) -> AdaptationLoop:
        """Build FAPA for a run, with every NLP the plan can need built before it starts.

        Raises:
            InputError: an unknown mode or solver.
        """
        fapa = make_fapa(robot, world, params, mode=mode, solver=solver)
        fapa.prepare(plan)
        return cls(fapa=fapa, horizon=fapa.params.horizon)

    def due(self, tick: int, margin: float) -> bool:
        """Whether FAPA runs at this tick."""
        self._tick = tick
        if margin < self.margin_trigger:
            return tick != self._last_tick
        return tick % self.period == 0 and (self._differs or margin < 5 * self.margin_trigger)

    def step(
        self, state: LipState, plan: Plan, candidate: Plan, t: float
    ) -> tuple[Plan, AdaptResult]:
        """Run FAPA; the plan to use (overridden when adapted) and the result."""
        self._last_tick = self._tick
        robust = self.fapa.with_margin(max(self.robust_margin, self.fapa.params.margin))
        res = robust.adapt(state, plan, candidate, t)
        solve_time, nlp = res.solve_time, res.solves
        if not res.found:
            res = self.fapa.adapt(state, plan, candidate, t)
            solve_time += res.solve_time
            nlp += res.solves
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
            "solve_ms": _solve_ms(self.solve_ms),
        }
