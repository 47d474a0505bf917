"""V-FAPA by best-first branch and bound over the patch assignments, within a deadline.

The options of each footstep l+1 .. l+F' (its candidate's patch and the
adjacent ones) are first reduced to those it can reach, with which option of
each footstep can follow which of the previous one
(:mod:`fapa.adaptation.reach`). A node of the tree assigns the first d
footsteps, and has no child that cannot follow; its completions use, per
footstep, only the options reachable from its assignment (:meth:`Search.forward`).
Its bound is the largest of

- the separable bound of :meth:`VFapa.lower_bounds` over its completions
  not solved yet (2 w_b per changed footstep, the distance of each
  candidate to its patch);
- the deviation cost of the convex relaxation of the remaining choices over
  those options (:mod:`fapa.adaptation.relax`), plus 2 w_b per footstep
  whose candidate's patch is not among them, solved by the first NLP solver
  for a node with at least :data:`RELAX_LEAVES` reachable leaves, once, with
  a hundred times the elastic weight (the deviation cost of an elastic
  solution bounds the relaxation's at any weight; at ρ first, a relaxation
  the larger weight then pruned took two solves, and one whose violation
  stayed below 2 mm at ρ gave a weaker bound). A child
  whose parent's relaxed solution satisfies its own relaxation has that
  solution as its own (no solve). A relaxation whose least violation is
  ≥ 2 mm with that weight prunes its node.

A leaf is the F-FAPA solve of its assignment (with the independent check); a
solution that costs at least the incumbent is not checked
(:meth:`~fapa.adaptation.strategy.Fapa.solve`'s cutoff). A search whose
root has fewer than :data:`RELAX_LEAVES` reachable leaves (no node would be
relaxed) solves them in the order of their separable bound until it reaches
the incumbent, without making the tree's nodes. Otherwise nodes are expanded
best first by an estimate: the parent's relaxed cost plus the cost of moving
the relaxed footstep onto the child's patch; a node whose bound reaches the
best verified cost is dropped. While no plan is held, a node whose relaxed
solution still violates (21) or (12)/(14) (an elastic solution, by less
than the pruning threshold), or whose relaxation's solve failed, is
deferred: queued again, its relaxation kept, behind every node not
deferred, and expanded when only deferred nodes are left; once a plan is
held the queue is best first again. (At the
enumeration's largest push on the benchmark's ``stones-12`` the ε-margin
search otherwise went down (22, 24, ·) and (22, 22, ·), whose relaxations
were elastic and whose leaves all failed (21), before (22, 10, ·), where the
plan was: 17 NLP solves to its first plan, 7 with the deferral.) The
previous solution's assignment (the
patches of the current plan) is solved first, so that a plan that still
works is found at once and bounds the rest; before it, when a search at a
larger margin ran at the same t_k (the robust search before the ε-margin
one), the assignment that search came nearest to a plan with
(:meth:`~fapa.adaptation.memory.SearchMemory.nearest`: the cheapest whose
solution missed (21) alone by less than the difference of the margins,
whose solution then satisfies this search's (21); else the least
violating). Until a plan is found, each relaxation is also rounded to the
reachable assignment nearest to it (a dive), solved at once. The searches at one footstep share what
:mod:`fapa.adaptation.memory` keeps: each NLP starts from its last solution
(with the larger elastic weight if that solve had needed it), a leaf
that gave no plan for the same problem (the refinement's before the search
of the same run) is not solved again, a relaxation that a search at a
larger margin M pruned on (21) by v is pruned at a margin m without a solve
when v − (M − m) is still at least the pruning threshold (each point's
violation of (21) moves by exactly M − m), a leaf off (12)/(14) whose
geometric test a deadline cut has the test made before it is solved again,
and a choice of
patches whose (12)/(14) cannot hold without (21) is skipped. A leaf found so
has the same test made on its siblings together (the relaxation of its last
footstep over the options that can follow its first ones), once per prefix:
when (12)/(14) cannot hold there either, the siblings are skipped (on the
benchmark's stepping stones a prefix such as (46, 29, ·) that no third
footstep completes otherwise cost a solve and a test per sibling); a
siblings' test a deadline cut is made by the next search before it solves a
sibling.

What is exact and what is not: the prefilter, the forward options, the
separable bound, the reuse of a parent's relaxed solution, the cutoff and
the pruning by the incumbent are exact. The relaxation is convex in the
patch choice but the NLP is not (bilinear position × timing terms of (21)),
so its local solve is a lower bound and an infeasibility proof only up to
that local solve, as are the geometric tests of the memory and the F-FAPA
solves the enumeration (:class:`~fapa.adaptation.vfapa.VFapaSearch`) relies
on; a warm start changes where those local solves begin (on the
benchmark's ``two-patches`` the tolerated push differs from the
enumeration's by one bisection step, 26.25 against 26.56 m/s²). The
memory's hint above and the deferral change the order in which the nodes
are expanded, and so which of them the incumbent prunes, not what a
complete search returns (up to those local solves). Without a deadline the search is
otherwise complete; with one it is anytime: when the deadline comes it
returns the best verified plan found, or a failure saying the budget was
spent — never an unchecked plan, and no NLP solve starts after the
deadline. A soft deadline replaces the deadline once a verified plan is
held: the search then returns that plan (the best so far, not proven best,
``complete`` False), as at the deadline.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
from dataclasses import replace

import numpy as np

from fapa.adaptation import solve as nlp_solve
from fapa.adaptation.memory import (
    IMPOSSIBLE,
    SearchMemory,
    geometric_violation,
    geometry_key,
)
from fapa.adaptation.names import Formulation, NlpSolver
from fapa.adaptation.problem import AdaptResult, FapaProblem
from fapa.adaptation.reach import Reach, Reachable
from fapa.adaptation.relax import Relaxation
from fapa.adaptation.strategy import BUDGET_SPENT, NOT_BETTER
from fapa.adaptation.tree import Node, Options, Search
from fapa.adaptation.vfapa import VFapa

log = logging.getLogger(__name__)

INFEASIBLE = nlp_solve.ESCALATE
"""A relaxation whose least violation reaches this [m] prunes its node."""
RELAX_LEAVES = 9
"""A node with fewer reachable leaves has them solved without a relaxation. A relaxation
costs about one leaf solve and prunes its node only a fraction of the time: at the
enumeration's largest pushes, 9 needs 10-35 % fewer NLP solves per search than 3 on the
benchmark's stepping stones and stairs, and on ``two-patches`` (at most 2 x 2 x 2
leaves) as few as the enumeration."""


class VFapaBranch(VFapa):
    """V-FAPA by best-first branch and bound with convex relaxations, within a deadline."""

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]  # VFapa's signature
        super().__init__(*args, **kwargs)
        self.reach = Reach(self.geometry)
        self.relaxation = Relaxation(self.geometry)
        self.memory = SearchMemory()  # shared by the copies of with_margin

    @property
    def nlp_solvers(self) -> tuple[tuple[Formulation, NlpSolver], ...]:
        return (*super().nlp_solvers, ("relaxed", self.attempts[0]))

    @property
    def _test_rho(self) -> float:
        """The elastic weight of the relaxations and geometric tests [1/m]: 100 ρ."""
        return self.params.elastic_weight * nlp_solve.ESCALATE_FACTOR

    def _adapt(
        self,
        problem: FapaProblem,
        t0: float,
        deadline: float,
        soft_deadline: float | None = None,
    ) -> AdaptResult:
        options = self.options(problem)
        memory = self.memory.at(problem.l)
        where = geometry_key(problem, tuple(tuple(o) for o in options))
        reach = memory.reach.get(where)
        if reach is None:  # the same for every search at this footstep with these options
            reach = memory.reach[where] = self.reach.filter(problem, options)
        empty = [problem.l + i + 1 for i, o in enumerate(reach.options) if not o]
        if empty:
            msg = f"infeasible: footstep {empty[0]} reaches none of its patches"
            return AdaptResult.failure(problem, msg, 0, t0)
        bounds = self.lower_bounds(problem, reach.options)
        s = Search(problem, reach, bounds, deadline, soft_deadline)
        # First the assignment a search at a larger margin at t_k (the robust
        # one before this) came nearest to a plan with (SearchMemory.nearest),
        # then the current plan's.
        near = memory.nearest(problem.t, self.params.margin)
        for first in dict.fromkeys((near, self.current_patches(problem))):
            if first is None or first in s.solved or s.late():
                continue
            if all(k in o for k, o in zip(first, reach.options, strict=True)):
                self._leaf(s, first, None)
        if s.reachable(()) < RELAX_LEAVES:  # no node would be relaxed
            self._in_order(s)
        else:
            self._best_first(s)
        return self._result(s, t0)

    def _best_first(self, s: Search) -> None:
        """The tree, best first from the root, until the queue or the time runs out."""
        s.push(0.0, s.separable((), s.forward(())), ())
        while s.queue and not s.late():
            if s.best is not None and s.waiting:
                s.undefer()
            node = heapq.heappop(s.queue)
            if node.bound >= s.incumbent - 1e-12:
                s.pruned += 1
            elif len(node.assigned) == len(s.options):
                if node.assigned not in s.solved:
                    self._leaf(s, node.assigned, node.guess)
            else:
                self._expand(s, node)

    def _in_order(self, s: Search) -> None:
        """The reachable leaves in the order of their separable bound, until it reaches the
        incumbent: the tree's order when no node is relaxed, without making its nodes."""
        leaves = sorted((s.leaf_bound(c), c) for c in s.completions(()))
        for j, (bound, combo) in enumerate(leaves):
            if bound >= s.incumbent - 1e-12:
                s.pruned += len(leaves) - j
                return
            if s.late():
                return
            if combo not in s.solved:
                self._leaf(s, combo, None)

    def _refine(self, problem: FapaProblem, t0: float, deadline: float) -> AdaptResult:
        """The current plan's and the candidate's assignments alone, as the leaves of a
        search solve them (the same warm starts from the memory)."""
        current, home = self.current_patches(problem), problem.patches
        options = [sorted({a, b}) for a, b in zip(current, home, strict=True)]
        links = [np.ones((len(a), len(b)), dtype=bool) for a, b in itertools.pairwise(options)]
        reach = Reachable(options, links)
        s = Search(problem, reach, self.lower_bounds(problem, reach.options), deadline)
        for combo in dict.fromkeys((current, home)):
            if not s.late():
                self._leaf(s, combo, None)
        s.late()  # (a solve the deadline cut)
        return self._result(s, t0)

    def _leaf(self, s: Search, combo: tuple[int, ...], guess: np.ndarray | None) -> None:
        """Solve the F-FAPA problem of a full assignment; keep it if it beats the incumbent.

        A solution that costs at least the incumbent is left unchecked
        (:data:`~fapa.adaptation.strategy.NOT_BETTER`).
        """
        s.solved.add(combo)
        p = s.problem
        memory, where = self.memory.at(p.l), (*s.where, combo)
        rho = self._test_rho
        known = self._known(s, combo, rho)
        if known is not None and known > IMPOSSIBLE:
            s.impossible += 1
            s.last = f"infeasible: (12)/(14) cannot hold (least violation {known:.2e} m)"
            return
        margin = self.params.margin
        done = (s.state, margin, combo)
        failed = memory.failure(done)
        if failed is not None:  # solved with no plan for this problem (by a refinement)
            s.repeated += 1
            s.last = failed
            return
        sub, high = self._leaf_problem(s, combo, guess)
        suspect = memory.suspect(where) if known is None and not s.late() else None
        if suspect is not None:  # a deadline left its geometric test to this search
            if self._geometric(s, sub, combo, rho, suspect) > IMPOSSIBLE:
                s.impossible += 1
                s.last = "infeasible: (12)/(14) cannot hold"
                return
            known = memory.violation(where)
        res = self.solve(sub, s.end, s.incumbent, escalated=high)
        memory.keep(("leaf", combo), res.x, res.escalated)
        if not res.found and math.isfinite(res.gap) and res.x is not None:
            cost = self.value_cost(sub, nlp_solve.values_of(sub, res.x))
            memory.near(p.t, margin, combo, res.gap, cost)
        if not res.found and res.complete and NOT_BETTER not in res.status:
            memory.fail(done, res.status)
        log.debug("leaf %s: %s, cost %.5f, %s", combo, res.found, res.cost, res.status)
        s.leaves += 1
        s.solves += res.solves
        s.last = res.status
        if res.found and res.cost < s.incumbent - 1e-12:
            s.best = res
        elif not res.found and res.x is not None and known is None:
            if self.checker.violated(sub, nlp_solve.subplan_of(sub, res.x)):
                # Its least violation is off (12)–(14): can they hold without (21)?
                if s.late():  # left to the next search at this footstep
                    memory.suspected(where, res.x)
                else:
                    self._geometric(s, sub, combo, rho, res.x)

    def _known(self, s: Search, combo: tuple[int, ...], rho: float) -> float | None:
        """The least violation of (12)/(14) known for a leaf (None: not tested; NaN: its
        own test's solve failed, not made again): its own test's, else its first
        footsteps' (their siblings' test, made now if a deadline left it to this search)."""
        memory = self.memory.at(s.problem.l)
        own = memory.violation((*s.where, combo))
        if (own is not None and not math.isnan(own)) or len(combo) < 2:
            return own
        prefix = (*s.where, self._prefix_key(s, combo[:-1]))
        siblings = memory.suspect(prefix) if not s.late() else None
        if siblings is not None:
            self._prefix_impossible(s, combo[:-1], rho, siblings)
        first = memory.violation(prefix)
        return own if first is None else first

    def _leaf_problem(
        self, s: Search, combo: tuple[int, ...], guess: np.ndarray | None
    ) -> tuple[FapaProblem, bool]:
        """A leaf's F-FAPA problem, from its last solution at this footstep if any (else
        ``guess``), and whether that solve ended with the larger elastic weight."""
        p, start, high = s.problem, self.memory.at(s.problem.l).start(("leaf", combo)), False
        if start is not None:
            guess, high = start
        if guess is not None and combo == p.patches:
            sub = self.builder.project_guess(replace(p, x0=np.clip(guess, p.lbx, p.ubx)))
        elif guess is not None:
            sub = self.builder.with_patches(p, combo, guess)
        elif combo != p.patches:
            sub = self.with_patches(p, combo)
        else:
            sub = p
        return sub, high

    def _geometric(
        self, s: Search, sub: FapaProblem, combo: tuple[int, ...], rho: float, x: np.ndarray
    ) -> float:
        """The geometric test of a leaf (and of its siblings when it fails); its violation."""
        memory, where = self.memory.at(s.problem.l), (*s.where, combo)
        v = geometric_violation(self.nlps, sub, self.attempts[0], rho, x)
        s.solves += 1
        memory.mark(where, v)
        if v > IMPOSSIBLE and len(combo) > 1:
            if s.late():  # the siblings' test left to the next search at this footstep
                memory.suspected((*s.where, self._prefix_key(s, combo[:-1])), x)
            else:
                self._prefix_impossible(s, combo[:-1], rho, x)
        return v

    @staticmethod
    def _prefix_key(s: Search, prefix: tuple[int, ...]) -> tuple[object, ...]:
        """The memory key of the relaxation of ``prefix``'s completions (as :meth:`_relax`'s)."""
        opts = s.forward(prefix)
        return ("relaxed", prefix, *opts[len(prefix) :])

    def _prefix_impossible(
        self, s: Search, prefix: tuple[int, ...], rho: float, x: np.ndarray
    ) -> None:
        """After a leaf whose (12)/(14) cannot hold: the geometric test of the relaxation
        of its siblings (its last footstep on the hull of its options), once per prefix.

        If (12)/(14) cannot hold there either, no sibling's can (up to the local
        solve): they are skipped, as the leaves the memory knows impossible.
        """
        key = (*s.where, self._prefix_key(s, prefix))
        memory = self.memory.at(s.problem.l)
        if memory.violation(key) is not None or len(s.children(prefix)) < 2:
            return
        rp = self.relaxation.problem(s.problem, s.forward(prefix), prefix, x)
        v = geometric_violation(self.nlps, rp, self.attempts[0], rho, rp.x0, form="relaxed")
        s.solves += 1
        memory.mark(key, v)

    def _expand(self, s: Search, node: Node) -> None:
        """Relax a node (when it has enough leaves), then queue its children."""
        d = len(node.assigned)
        opts = s.forward(node.assigned)
        bound, x, relaxed = node.bound, node.guess, None
        relaxed_cost, doubtful = bound, False
        if s.reachable(node.assigned) >= RELAX_LEAVES:
            out: tuple[float, np.ndarray | None, float | None] | None
            if node.done is not None:  # deferred: relaxed already
                out = node.done
            elif node.relaxed is not None:  # its parent's relaxed solution is its own
                s.reused += 1
                out = (self._relaxed_bound(s, node.assigned, opts, node.relaxed), x, node.relaxed)
                doubtful = node.doubtful
            elif s.late():
                return
            else:
                out, doubtful = self._relax(s, node, opts)
            if out is None:
                s.pruned += 1
                return
            relaxed_cost, x, relaxed = out
            bound = max(bound, relaxed_cost)
            if bound >= s.incumbent - 1e-12:
                s.pruned += 1
                return
            if doubtful and s.best is None:
                s.defer(node, (bound, x, relaxed))
                return
            if s.best is None and x is not None:
                self._dive(s, node.assigned, x)
                if bound >= s.incumbent - 1e-12:
                    s.pruned += 1
                    return
        for k in opts[d]:
            child = (*node.assigned, k)
            child_opts = s.forward(child)
            child_bound = max(bound, s.separable(child, child_opts))
            same = None
            if relaxed is not None and x is not None and self._fits(s, x, child_opts):
                same = relaxed  # x is feasible for the child's relaxation: its solution too
                child_bound = max(child_bound, self._relaxed_bound(s, child, child_opts, same))
            est = relaxed_cost + (0.0 if x is None else self._move(s, x, d, k))
            s.push(
                max(est, child_bound), child_bound, child, x, same, doubtful and same is not None
            )

    def _fits(self, s: Search, x: np.ndarray, opts: Options) -> bool:
        """Whether x satisfies the patch rows and height bounds of the relaxation of ``opts``."""
        pt, fixed = s.point(x), s.problem.fixed
        for i, o in enumerate(opts):
            if fixed[i]:
                continue
            ok = pt.fits.get((i, o))
            if ok is None:
                a, b = self.relaxation.rows(o)
                lo, hi = self.relaxation.heights(o)
                inside = not np.any(a @ pt.xy[i] > b + nlp_solve.GEO_TOL)
                ok = pt.fits[(i, o)] = inside and lo - 1e-9 <= pt.z[i] <= hi + 1e-9
            if not ok:
                return False
        return True

    def _dive(self, s: Search, assigned: tuple[int, ...], x: np.ndarray) -> None:
        """Solve the reachable completion nearest to a relaxed solution (if not solved yet)."""
        d, m = len(assigned), len(s.options)
        # Backward: the cheapest continuation from each option of each footstep.
        cost = [self._moves(s, x, m - 1)]
        for i in range(m - 2, d - 1, -1):
            link = s.reach.links[i]
            later = np.where(link, cost[0][None, :], math.inf).min(axis=1)
            cost.insert(0, later + self._moves(s, x, i))
        combo = list(assigned)
        allowed = np.array([k in s.children(assigned) for k in s.options[d]])
        for i in range(d, m):
            j = int(np.argmin(np.where(allowed, cost[i - d], math.inf)))
            if not np.isfinite(cost[i - d][j]) or not allowed[j]:
                return
            combo.append(s.options[i][j])
            if i + 1 < m:
                allowed = s.reach.links[i][j]
        leaf = tuple(combo)
        if leaf not in s.solved and not s.late():
            self._leaf(s, leaf, x)

    def _move(self, s: Search, x: np.ndarray, i: int, k: int) -> float:
        """The cost of moving footstep l+1+i of a relaxed solution onto patch k (an estimate)."""
        return float(self._moves(s, x, i)[s.index[i][k]])

    def _moves(self, s: Search, x: np.ndarray, i: int) -> np.ndarray:
        """:meth:`_move` onto each option of footstep l+1+i, in the order of ``s.options[i]``."""
        pt = s.point(x)
        hit = pt.moves.get(i)
        if hit is None:
            fp, ks = self.params, s.arrays[i]
            dist = self.geometry.distances(pt.xy[i], ks)
            dz = pt.z[i] - self.geometry.heights[ks]
            hit = min(fp.w_x, fp.w_y) * dist**2 + fp.w_z * dz**2
            cand = s.problem.candidate_patches[i]
            if cand in s.index[i]:
                hit[ks != cand] += 2.0 * fp.w_b
            pt.moves[i] = hit
        return hit

    def _relax(
        self, s: Search, node: Node, opts: Options
    ) -> tuple[tuple[float, np.ndarray | None, float | None] | None, bool]:
        """The relaxation's cost bound, solution and its deviation cost (None: infeasible,
        prune), and whether it is doubtful: its solution violates (21) or (12)/(14)
        beyond tolerance (elastic, the violation below :data:`INFEASIBLE`), or the
        solve failed (no solution: the parent's bound).

        ``opts``: the options of each footstep the node's completions use.
        """
        key = ("relaxed", node.assigned, *opts[len(node.assigned) :])
        memory, where = self.memory.at(s.problem.l), (*s.where, key)
        known = memory.violation(where)
        if known is not None and known > IMPOSSIBLE:
            s.impossible += 1
            return None, False
        margin = self.params.margin
        if memory.least((s.state, key), margin) >= INFEASIBLE:  # pruned at a larger margin
            s.impossible += 1
            return None, False
        start = memory.start(key)
        guess = node.guess if start is None else start[0]
        rp = self.relaxation.problem(s.problem, opts, node.assigned, guess)
        # With a hundred times the elastic weight at once (as a leaf's retry): the
        # deviation cost of its solution bounds the cost as one at ρ does (at any
        # weight), and a violation that stays >= INFEASIBLE prunes without the solve
        # at ρ first.
        rho = self._test_rho
        limit, name = self._bound(np.zeros(3)), self.attempts[0]
        run = nlp_solve.run_nlp(self.nlps, rp, name, rho, limit, form="relaxed")
        s.solves += 1
        s.relaxations += 1
        violation = nlp_solve.violation(run.slack, margin)
        infeasible = run.success and violation >= INFEASIBLE
        memory.keep(key, run.x if run.success else None, True)
        if infeasible:
            log.debug("relaxation %s: infeasible", node.assigned)
            geometric = np.max(run.slack[3:], initial=0.0) > np.max(run.slack[:3])
            if np.max(run.slack[3:], initial=0.0) <= nlp_solve.GEO_TOL:  # on (21) alone
                memory.pruned((s.state, key), margin, float(np.max(run.slack[:3])))
            if known is None and geometric and not s.late():  # can (12)/(14) hold?
                v = geometric_violation(self.nlps, rp, name, rho, run.x, form="relaxed")
                s.solves += 1
                memory.mark(where, v)
            return None, False
        if not run.success:
            return (node.bound, None, None), True  # no information: the parent's bound
        vals = nlp_solve.values_of(rp, run.x)
        deviation = float(np.sum(self.params.weights * (vals - rp.candidate) ** 2))
        bound = self._relaxed_bound(s, node.assigned, opts, deviation)
        log.debug("relaxation %s: bound %.5f, incumbent %.5f", node.assigned, bound, s.incumbent)
        return (bound, run.x, deviation), violation > 0.0

    def _relaxed_bound(
        self, s: Search, assigned: tuple[int, ...], opts: Options, deviation: float
    ) -> float:
        """A relaxation's deviation cost plus 2 w_b per patch change its completions all make."""
        p = s.problem
        changes = sum(
            1 for i, k in enumerate(assigned) if k != p.candidate_patches[i] and not p.fixed[i]
        )
        missing = sum(
            1 for i in range(len(assigned), len(opts)) if p.candidate_patches[i] not in opts[i]
        )
        return deviation + 2.0 * self.params.w_b * (changes + missing)

    def _result(self, s: Search, t0: float) -> AdaptResult:
        note = (
            f"branch and bound: {s.solves} solves, {s.relaxations} relaxations "
            f"({s.reused} reused), "
            f"{s.leaves} assignments solved, {s.impossible} known impossible, "
            f"{s.pruned} nodes pruned, {s.deferred} deferred, {s.repeated} failed before"
        )
        if s.timed_out:
            note += f", {BUDGET_SPENT}"
        done = not s.timed_out
        if s.best is None:
            status = f"no assignment found ({note}; last: {s.last})"
            return replace(AdaptResult.failure(s.problem, status, s.solves, t0), complete=done)
        return replace(s.best, status=f"{s.best.status} ({note})", solves=s.solves, complete=done)
