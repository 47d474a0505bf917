"""What a V-FAPA search leaves the next at the same footstep: warm starts, impossible choices.

During step l the next searches (the ε-margin one after the robust one, the
scheduled ones every 100 ms) see the same patches, the same pose of footstep
l (18) and nearly the same state:

- the last NLP solution of each leaf and relaxation is where the next solve
  of the same NLP starts (a guess only: clipped to the bounds and moved into
  the patches first), with the elastic weight that solve ended with: a
  barely infeasible solve is retried with a hundred times ρ, and starting
  there from the retry's last solution spares the first solve;
- the reachability prefilter's options (:mod:`fapa.adaptation.reach`)
  depend only on the pose of footstep l, the footsteps (20) fixes and the
  candidate's patches;
- the F-FAPA solves of a search that failed on (21) alone (with (12)/(14)
  satisfied), with their least violation and the cost of their solution:
  the ε-margin search after the robust one at the same t_k first solves
  the cheapest of those whose violation is below the difference of the
  margins (that solution satisfies the ε-margin problem: a plan at ε at
  most that costly exists, up to the independent check), else the least
  violating;
- the relaxations that a search at a larger margin M pruned on (21), by a
  least violation v: at a margin m the same relaxation misses (21) by
  v − (M − m) (the bound of (21) is W d/2 − margin, and the least violation
  of each point moves by exactly the difference), and is pruned without a
  solve when that is still at least the pruning threshold (not so a leaf's
  solve: at the elastic weight ρ its violation is traded against the cost,
  and on the benchmark's ``two-patches`` an assignment the robust search
  missed by more than 3.5 mm gave the ε-margin plan);
- the F-FAPA solves that gave no plan, with their status, per problem
  (the state, t_k, the plans, the margin) and assignment: the search after
  the refinement of the same run (:meth:`~fapa.adaptation.strategy.Fapa.refine`
  of the current plan's patches and the candidate's) does not solve them
  again (the same NLP from its own last solution);
- an assignment (or a relaxation of a partial one) whose kinematic region
  (12), yaw bounds and patches (14) cannot hold together, whatever the
  state, stays impossible: the geometric test (:func:`geometric_violation`)
  is the same NLP with the rows of (21) dropped and a hundred times the
  elastic weight, whose least violation of (12)/(14) is then not traded
  against the cost. Like every NLP solve here, it is local; one that fails
  (on the Talos walk mostly at the SQP's iteration limit, 3–4 ms) is noted
  too and not made again at this footstep: the same NLP from about the same
  start failed again in every urgent run of the ticks that followed. A
  search whose deadline came before the test of a leaf off (12)/(14), or of
  its siblings after it failed, leaves its solution to the next search,
  which makes the test before solving that leaf or a sibling.

Both are forgotten when the current footstep changes.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, TypeVar

import numpy as np

from fapa.adaptation import solve as nlp_solve
from fapa.adaptation.names import Formulation, NlpSolver
from fapa.adaptation.problem import TH, FapaProblem, X
from fapa.adaptation.reach import Reachable
from fapa.adaptation.solvers import NlpLibrary

IMPOSSIBLE = 1e-6
"""A least violation of (12)/(14) above this [m] without (21) makes an assignment impossible."""
LIMIT = 500
"""Entries kept per footstep (a search solves tens)."""


def geometric_violation(
    nlps: NlpLibrary,
    problem: FapaProblem,
    name: NlpSolver,
    rho: float,
    x0: np.ndarray,
    form: Formulation = "fixed",
) -> float:
    """The least violation [m] of (12)/(14) of ``problem``'s patches, (21) dropped.

    ``rho``: the elastic weight [1/m] (a hundred times FAPA's, or more);
    ``form``: ``"relaxed"`` for a relaxation. NaN when the solver fails.
    """
    unbounded = np.full(3, np.inf)
    run = nlp_solve.run_nlp(nlps, problem, name, rho, unbounded, x0=x0, form=form)
    if not run.success:
        return float("nan")
    return float(np.max(run.slack[3:], initial=0.0))


def problem_key(problem: FapaProblem) -> tuple[Hashable, ...]:
    """What an F-FAPA solve of ``problem`` depends on, besides its patches and margin."""
    st = problem.state
    state = np.concatenate([st.com, st.com_velocity, st.zmp]).tobytes()
    plans = problem.current.tobytes() + problem.candidate.tobytes()
    return (problem.t, problem.n, problem.fixed, state, plans)


_Table = TypeVar("_Table", bound=dict[Any, Any])


def _room(table: _Table) -> _Table:
    """The table, emptied first when it holds :data:`LIMIT` entries (memory stays bounded)."""
    if len(table) >= LIMIT:
        table.clear()
    return table


def geometry_key(problem: FapaProblem, choice: Hashable) -> tuple[Hashable, ...]:
    """What the geometric test of a choice of patches depends on, besides the world and robot."""
    fixed = tuple(
        tuple(problem.current[i + 1, X : TH + 1]) for i, f in enumerate(problem.fixed) if f
    )
    return (problem.n, tuple(problem.current[0, X : TH + 1]), problem.fixed, fixed, choice)


class SearchMemory:
    """Warm starts and impossible assignments of the searches at the current footstep."""

    def __init__(self) -> None:
        self.l = -1
        self.starts: dict[Hashable, tuple[np.ndarray, bool]] = {}
        self.impossible: dict[Hashable, float] = {}
        self.reach: dict[Hashable, Reachable] = {}
        """The reachability prefilter's result per pose of footstep l and options."""
        self.relaxed: dict[Hashable, list[tuple[float, float]]] = {}
        """Per problem and relaxation: (margin, least violation of (21)) of its solves
        that pruned it on (21)."""
        self.failed: dict[Hashable, str] = {}
        """Per problem and assignment: the status of its F-FAPA solve that gave no plan."""
        self.suspects: dict[Hashable, np.ndarray] = {}
        """Per assignment (or its siblings' relaxation): a solution off (12)/(14) whose
        geometric test a deadline cut."""
        self.gaps: dict[tuple[float, float], list[tuple[float, float, tuple[int, ...]]]] = {}
        """Per (t_k, margin): (least violation of (21), cost, assignment) of the solves
        that failed on (21) alone."""

    def at(self, l: int) -> SearchMemory:
        """Itself, emptied if the current footstep is no longer ``l``."""
        if l != self.l:
            self.l = l
            for table in (
                self.starts,
                self.impossible,
                self.reach,
                self.failed,
                self.suspects,
                self.relaxed,
                self.gaps,
            ):
                table.clear()
        return self

    def start(self, key: Hashable) -> tuple[np.ndarray, bool] | None:
        """The last solution of an NLP and whether it took the larger elastic weight
        (None: not solved at this footstep)."""
        return self.starts.get(key)

    def keep(self, key: Hashable, x: np.ndarray | None, escalated: bool = False) -> None:
        if x is not None:
            _room(self.starts)[key] = (x, escalated)

    def suspect(self, key: Hashable) -> np.ndarray | None:
        """A solution of an assignment off (12)/(14) whose geometric test (or its
        siblings', under the key of their relaxation) was not made (None: none),
        once: the test is then made."""
        return self.suspects.pop(key, None)

    def suspected(self, key: Hashable, x: np.ndarray) -> None:
        _room(self.suspects)[key] = x

    def violation(self, key: Hashable) -> float | None:
        """The least violation of (12)/(14) known for an assignment (None: not tested;
        NaN: its test's solve failed)."""
        return self.impossible.get(key)

    def mark(self, key: Hashable, violation: float) -> None:
        """Note a geometric test's result (NaN when its solve failed: not made again)."""
        _room(self.impossible)[key] = violation

    def failure(self, key: Hashable) -> str | None:
        """The status of a solve of this problem and assignment that gave no plan (None: none)."""
        return self.failed.get(key)

    def fail(self, key: Hashable, status: str) -> None:
        _room(self.failed)[key] = status

    def pruned(self, key: Hashable, margin: float, violation: float) -> None:
        """Note that a relaxation's solve at ``margin`` [m] missed (21) by ``violation``."""
        _room(self.relaxed).setdefault(key, []).append((margin, violation))

    def least(self, key: Hashable, margin: float) -> float:
        """The least violation [m] of (21) a relaxation's solves at larger margins M than
        ``margin`` [m] imply at ``margin``: theirs minus M − ``margin`` (0: none noted)."""
        return max(
            (v - (m - margin) for m, v in self.relaxed.get(key, ()) if m > margin), default=0.0
        )

    def near(
        self, t: float, margin: float, combo: tuple[int, ...], gap: float, cost: float
    ) -> None:
        """Note that ``combo``'s solve at (t_k, margin) missed (21) alone, by ``gap`` [m],
        at ``cost``."""
        _room(self.gaps).setdefault((t, margin), []).append((gap, cost, combo))

    def nearest(self, t: float, margin: float) -> tuple[int, ...] | None:
        """Of the failed solves noted at t_k with a larger margin M than ``margin`` [m]:
        the cheapest whose violation is below M − ``margin``, else the least violating
        (None: none noted)."""
        noted = [(m, v) for (tk, m), vs in self.gaps.items() if tk == t and m > margin for v in vs]
        if not noted:
            return None
        fits = [(cost, combo) for m, (gap, cost, combo) in noted if gap < m - margin]
        if fits:
            return min(fits)[1]
        return min(v for _, v in noted)[2]
