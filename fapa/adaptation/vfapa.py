"""V-FAPA: each footstep on its candidate's patch or an adjacent one; by enumeration.

The patch changes cost 2 w_b per footstep moved. :class:`VFapaSearch`
enumerates the assignments (each footstep l+1 .. l+F' on its candidate patch
or one adjacent to it), each an F-FAPA solve, in order of a lower bound on
their cost: 2 w_b per changed footstep plus, per footstep, the weighted
squared distance of its candidate to the patch (position and height).
Assignments that are kinematically impossible (a height change outside the
bounds, or patches farther apart than the kinematic region reaches) are
skipped; the enumeration stops when the bound reaches the best verified cost.
Without a deadline (or ``max_time``, or a soft deadline) it is exact up to
the local NLP solves: no assignment that could beat the best plan is left
unsolved. Its cost grows as (patches per footstep)^F;
:class:`~fapa.adaptation.branch.VFapaBranch` is the default.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import ClassVar

import numpy as np

from fapa.adaptation.names import Mode
from fapa.adaptation.problem import AdaptResult, FapaProblem, Z
from fapa.adaptation.strategy import BUDGET_SPENT, Fapa


class VFapa(Fapa):
    """The variable-patch strategies: the patch options, their cost and its lower bounds."""

    mode: ClassVar[Mode] = "v-fapa"

    def value_cost(self, problem: FapaProblem, values: np.ndarray) -> float:
        """The deviation cost plus 2 w_b per footstep on another patch than its candidate's."""
        return super().value_cost(problem, values) + 2.0 * self.params.w_b * problem.changes

    def options(self, problem: FapaProblem) -> list[list[int]]:
        """Patches each footstep l+1 .. l+F' may be assigned to (candidate's first)."""
        out = []
        for i, kk in enumerate(problem.candidate_patches):
            if problem.fixed[i]:
                out.append([problem.patches[i]])
            else:
                out.append([kk, *self.world.adjacent(kk)])
        return out

    def lower_bounds(
        self, problem: FapaProblem, options: Sequence[Sequence[int]]
    ) -> list[dict[int, float]]:
        """Per footstep and option, a lower bound on that choice's part of the cost."""
        fp = self.params
        w_xy = min(fp.w_x, fp.w_y)
        out = []
        for i, opts in enumerate(options):
            if problem.fixed[i]:
                out.append(dict.fromkeys(opts, 0.0))  # constant; counted in the exact cost
                continue
            cand, ks = problem.candidate[i + 1], np.asarray(opts, dtype=np.int64)
            dist = self.geometry.distances(cand[:2], ks)
            change = np.where(ks != problem.candidate_patches[i], 2.0 * fp.w_b, 0.0)
            bound = change + w_xy * dist**2 + fp.w_z * (cand[Z] - self.geometry.heights[ks]) ** 2
            out.append(dict(zip(opts, bound.tolist(), strict=True)))
        return out


class VFapaSearch(VFapa):
    """V-FAPA by enumeration of the patch assignments, pruned by a lower bound."""

    def _ordered(self, problem: FapaProblem) -> list[tuple[float, tuple[int, ...]]]:
        """Every assignment with its lower bound, lowest first (then fewest changes)."""
        options = self.options(problem)
        bounds = self.lower_bounds(problem, options)
        combos = []
        for combo in itertools.product(*options):
            lb = sum(bounds[i][kk] for i, kk in enumerate(combo))
            changes = sum(a != c for a, c in zip(combo, problem.candidate_patches, strict=True))
            combos.append((lb, changes, combo))
        combos.sort(key=lambda c: (c[0], c[1]))
        return [(lb, combo) for lb, _, combo in combos]

    def _adapt(
        self,
        problem: FapaProblem,
        t0: float,
        deadline: float,
        soft_deadline: float | None = None,
    ) -> AdaptResult:
        if self.params.max_time is not None:
            deadline = min(deadline, t0 + self.params.max_time)
        best: AdaptResult | None = None
        solves = skipped = 0
        last_status = "no assignment"
        timed_out = False
        for lb, combo in self._ordered(problem):
            if best is not None and lb >= best.cost - 1e-12:
                break
            end = deadline if best is None or soft_deadline is None else soft_deadline
            if time.perf_counter() >= end:
                timed_out = True
                break
            if self.geometry.unreachable(problem, combo):
                skipped += 1
                continue
            sub = problem if combo == problem.patches else self.with_patches(problem, combo)
            res = self.solve(sub, end)
            solves += res.solves
            last_status = res.status
            if res.found and (best is None or res.cost < best.cost - 1e-12):
                best = res
        note = f"{solves} solves, {skipped} assignments impossible"
        if timed_out:
            note += f", {BUDGET_SPENT}"
        if best is None:
            status = f"no assignment found ({note}; last: {last_status})"
            failure = AdaptResult.failure(problem, status, solves, t0)
            return replace(failure, complete=not timed_out)
        return replace(
            best, status=f"{best.status} ({note})", solves=solves, complete=not timed_out
        )
