"""The state of one V-FAPA branch-and-bound search: its nodes, queue, options and bounds.

:class:`~fapa.adaptation.branch.VFapaBranch` makes one :class:`Search` per
search; what outlives a search is in :mod:`fapa.adaptation.memory`.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from fapa.adaptation.memory import geometry_key, problem_key
from fapa.adaptation.problem import AdaptResult, FapaProblem, X, Y, Z
from fapa.adaptation.reach import Reachable

Options = tuple[tuple[int, ...], ...]
"""Per footstep l+1 .. l+F', the patches it may use."""


class Point:
    """A relaxed solution's footsteps l+1 .. l+F', with the estimates asked of it.

    A node's children share their parent's relaxed solution: each asks whether
    it fits their relaxations and what moving one of its footsteps onto a patch
    costs (:meth:`~fapa.adaptation.branch.VFapaBranch._fits`, ``_move``), mostly
    of the same footsteps and patches.
    """

    def __init__(self, x: np.ndarray, n: int) -> None:
        self.x = x
        self.xy = [np.array([x[X * n + i + 1], x[Y * n + i + 1]]) for i in range(n - 1)]
        self.z = [float(x[Z * n + i + 1]) for i in range(n - 1)]
        self.moves: dict[int, np.ndarray] = {}  # per footstep, over its options
        self.fits: dict[tuple[int, tuple[int, ...]], bool] = {}


@dataclass(order=True)
class Node:
    """A partial assignment in the queue, ordered by its tier, then its estimate."""

    tier: int  # 1: deferred (no plan held, its relaxation doubtful: VFapaBranch._relax)
    key: float
    depth: int  # minus the number of footsteps assigned: deeper first on ties
    seq: int
    bound: float = field(compare=False)
    assigned: tuple[int, ...] = field(compare=False)
    guess: np.ndarray | None = field(compare=False, default=None)
    relaxed: float | None = field(compare=False, default=None)
    """The deviation cost of ``guess`` when it solves this node's relaxation too."""
    done: tuple[float, np.ndarray | None, float | None] | None = field(compare=False, default=None)
    """A deferred node's relaxation: its bound, solution and deviation cost."""
    doubtful: bool = field(compare=False, default=False)
    """``guess``, with ``relaxed``, violates (21) or (12)/(14) beyond tolerance."""


@dataclass
class Search:
    """The state of one search: the tree's data, the queue, the incumbent and the counts."""

    problem: FapaProblem
    reach: Reachable
    bounds: list[dict[int, float]]
    deadline: float
    soft_deadline: float | None = None
    best: AdaptResult | None = None
    solved: set[tuple[int, ...]] = field(default_factory=set)
    queue: list[Node] = field(default_factory=list)
    solves: int = 0
    relaxations: int = 0
    reused: int = 0
    impossible: int = 0
    leaves: int = 0
    pruned: int = 0
    deferred: int = 0
    repeated: int = 0
    waiting: bool = False  # deferred nodes are in the queue behind the others
    timed_out: bool = False
    last: str = "no assignment"
    _seq: itertools.count = field(default_factory=itertools.count)

    def __post_init__(self) -> None:
        self.options = self.reach.options
        self.index = [{k: j for j, k in enumerate(o)} for o in self.options]
        self.arrays = [np.asarray(o, dtype=np.int64) for o in self.options]
        self.counts = self.reach.completions
        self.where = geometry_key(self.problem, ())[:-1]  # + (choice,): a memory key
        self.state = problem_key(self.problem)
        self._forward: dict[tuple[int, ...], Options] = {}
        self._points: dict[int, Point] = {}

    @property
    def incumbent(self) -> float:
        return math.inf if self.best is None else self.best.cost

    def push(
        self,
        key: float,
        bound: float,
        assigned: tuple[int, ...],
        guess: np.ndarray | None = None,
        relaxed: float | None = None,
        doubtful: bool = False,
    ) -> None:
        depth, seq = -len(assigned), next(self._seq)
        node = Node(0, key, depth, seq, bound, assigned, guess, relaxed, doubtful=doubtful)
        heapq.heappush(self.queue, node)

    def defer(self, node: Node, done: tuple[float, np.ndarray | None, float | None]) -> None:
        """Queue a node again behind every node not deferred, with its relaxation solved."""
        self.deferred += 1
        self.waiting = True
        heapq.heappush(self.queue, replace(node, tier=1, done=done))

    def undefer(self) -> None:
        """Best first again (once a plan is held): the deferred nodes by their estimates."""
        for n in self.queue:
            n.tier = 0
        heapq.heapify(self.queue)
        self.waiting = False

    @property
    def end(self) -> float:
        """No NLP solve starts after this: the deadline, the soft one once a plan is held."""
        if self.best is None or self.soft_deadline is None:
            return self.deadline
        return self.soft_deadline

    def late(self) -> bool:
        if time.perf_counter() >= self.end:
            self.timed_out = True
        return self.timed_out

    def children(self, assigned: tuple[int, ...]) -> list[int]:
        """The options of the next footstep that can follow the assignment."""
        d = len(assigned)
        if d == 0:
            return list(self.options[0])
        row = self.reach.links[d - 1][self.index[d - 1][assigned[-1]]]
        return [k for k, ok in zip(self.options[d], row, strict=True) if ok]

    def forward(self, assigned: tuple[int, ...]) -> Options:
        """Per footstep, the options that the reachable completions of ``assigned`` use."""
        hit = self._forward.get(assigned)
        if hit is not None:
            return hit
        out: list[tuple[int, ...]] = [(k,) for k in assigned]
        if len(assigned) < len(self.options):
            cur = self.children(assigned)
            out.append(tuple(cur))
            for i in range(len(assigned), len(self.options) - 1):
                rows = self.reach.links[i][[self.index[i][k] for k in cur]]
                cur = [
                    k for k, ok in zip(self.options[i + 1], np.any(rows, axis=0), strict=True) if ok
                ]
                out.append(tuple(cur))
        self._forward[assigned] = result = tuple(out)
        return result

    def point(self, x: np.ndarray) -> Point:
        """The footsteps of a relaxed solution, with the estimates its children ask for."""
        hit = self._points.get(id(x))
        if hit is None or hit.x is not x:
            hit = self._points[id(x)] = Point(x, self.problem.n)
        return hit

    def completions(self, assigned: tuple[int, ...]) -> list[tuple[int, ...]]:
        """Every reachable full assignment that extends ``assigned``."""
        if len(assigned) == len(self.options):
            return [assigned]
        return [c for k in self.children(assigned) for c in self.completions((*assigned, k))]

    def reachable(self, assigned: tuple[int, ...]) -> float:
        """The number of reachable full assignments that extend ``assigned``."""
        if not assigned:
            return float(np.sum(self.counts[0])) if self.counts else 1.0
        return float(self.counts[len(assigned) - 1][self.index[len(assigned) - 1][assigned[-1]]])

    def leaf_bound(self, assigned: tuple[int, ...]) -> float:
        """The separable bound of the footsteps ``assigned`` fixes (of a leaf: its own)."""
        return sum(self.bounds[i][k] for i, k in enumerate(assigned))

    def separable(self, assigned: tuple[int, ...], opts: Options) -> float:
        """Lower bound of the separable cost over the completions not solved yet.

        ``opts``: :meth:`forward` of ``assigned``.
        """
        fixed = self.leaf_bound(assigned)
        free = range(len(assigned), len(self.options))
        rest = [sorted(self.bounds[i][k] for k in opts[i]) for i in free]
        best = fixed + sum(r[0] for r in rest)
        first = assigned + tuple(min(opts[i], key=self.bounds[i].__getitem__) for i in free)
        if first not in self.solved or any(len(r) > 1 and r[1] <= r[0] for r in rest):
            return best  # (with a tie, another leaf has the same bound)
        # A leaf other than the best differs from it in one footstep at least.
        return min((best - r[0] + r[1] for r in rest if len(r) > 1), default=math.inf)
