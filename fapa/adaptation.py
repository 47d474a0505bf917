"""Feasibility-Aware Plan Adaptation (Sect. V of the paper): F-FAPA and V-FAPA.

At a time t_k with the measured LIP state, FAPA adapts the footsteps
l .. l+F of the current plan (l: the current step, see :mod:`fapa.plan`) —
positions x, y, z, yaw θ and timings T_ds, T_ss — so that the IS-MPC QP built
at t_k from the overridden plan is feasible, while staying close to the
candidate (original) plan. The caller overrides the plan with the result:
``plan = plan.override(res.l, res.subplan)`` when ``res.found and res.adapted``.

The nonlinear program (built once with CasADi per subplan size and number of
later footsteps inside the preview, and cached; everything that changes from
one call to the next is a parameter or a variable bound):

* cost: Σ w ‖candidate − variable‖² over x, y, z, θ, T_ds, T_ss of the
  subplan, the candidate being the original plan's values (V-FAPA adds
  w_b ‖B̂ − B‖²: 2 w_b per footstep moved to another patch);
* kinematic region (12) of footstep j in the frame of footstep j − 1, the
  rotation R(θ_{j−1}) a variable for j ≥ l + 2, with the height and yaw bounds;
* timings (13) for j = l .. l+F, except the final standing phase of the plan's
  last footstep, which keeps its duration;
* patch (14): footstep j in the patch of the candidate footstep j, at its
  height; V-FAPA: the candidate patch or one adjacent to it ((16)–(17));
* current footstep (18)–(20), as variable bounds: footstep l keeps its pose; in
  its single support T_ds^l is fixed; closer than ``t_change`` to the end of
  step l, footstep l + 1 is fixed (pose and timings). The current phase cannot
  end in the past: T_ds^l ≥ t_k − t_s^l + δ in double support,
  T_ds^l + T_ss^l ≥ t_k − t_s^l + δ in single support;
* gait feasibility (21): eq. (9) on the three axes, anticipative tail included,
  the moving-box centres written as functions of the subplan's positions and
  timings, a margin ε inside the interval. Footsteps after l + F that may start
  within the preview keep their positions and durations but start when the
  adapted timings let them; anchors follow the plan's rule.

The moving-box centre enters (9) only through exponentially weighted sums of
its samples at t_k + iδ, i = 1..P. With the weights of (9) — the vector w of
the control horizon continued by the anticipative tail — every transition of
the box from anchor j − 1 to anchor j contributes (a_j − a_{j−1}) G(t_s^j − t_k,
T_ds^j), where

    G(u, T) = Σ_{i=1}^{P} α_i clip((iδ − u)/T, 0, 1),
    α_i = λ^{i−1} (1 − λ)² / (ηδ) (i < P),  α_P = λ^{P−1} (1 − λ) / (ηδ),

λ = e^{−ηδ}. :func:`transition_weight` evaluates G in closed form, at a cost
independent of P: each clipped ramp is the difference of two ramps, and
Σ α_i max(iδ − v, 0) is a geometric sum over the samples after v, the first of
which is ⌊v/δ⌋ + 1. That sampled form is piecewise linear in the timings, with
a kink whenever a transition boundary crosses a sample time, and the NLP
solvers stall on those kinks; the NLP therefore uses the same closed form with
the unrounded index v/δ, which is smooth, equal to the sampled sum when v is a
multiple of δ and within 4.5e-5 s of it in between.

The guarantee does not rest on that approximation: every solution is checked
before it is reported, independently of the NLP — the timing bounds (13), the
kinematic region (12) and the patches (14), the phase at t_k, and the exact
sampled eq. (9) (:func:`fapa.mpc.feasibility_from`, Prop. 1: the IS-MPC QP is
then feasible) of the IS-MPC problem of the overridden plan. When only (9)
fails, by the approximation, the NLP is solved again with (21) tightened by
the deficit; a solution that still fails is reported with ``found=False``.

The NLP is elastic: the rows of (21) and those of (12)/(14) of each footstep
have a nonnegative slack weighted by ρ in the cost, so that every solve ends
at a point instead of a solver failure, and an infeasible adaptation at the
least violation. A solution is accepted only with the slacks of (12)/(14) at
zero and those of (21) within min(ε/2, 1 µm) (a small violation is retried
with a larger ρ first). The margin ε is read at every call, so a caller may
ask for a plan deeper inside the region by changing ``params.margin``.

Solvers (:data:`SOLVERS`). F-FAPA: ``"ipopt"`` (the paper's); ``"sqp"``,
CasADi ``sqpmethod`` with DAQP and a limited-memory BFGS Hessian,
warm-started from the current plan; ``"default"``, ``sqp`` with ipopt as the
fallback when it does not converge. V-FAPA: ``"bonmin"`` (the paper's MINLP,
big-M (16)–(17)); ``"default"`` and ``"ipopt"``, an exact enumeration of the
patch assignments, each an F-FAPA solve with that F-FAPA solver, in order of a
lower bound on their cost and pruned by it (:meth:`Fapa.adapt`).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from shapely.geometry import Polygon

from fapa.errors import InputError, PlanError
from fapa.mpc import (
    LipState,
    MpcParams,
    StabilityRow,
    feasibility_from,
    frame_state,
    stability_row,
)
from fapa.plan import Footstep, Plan
from fapa.robot import RobotParams
from fapa.world import Patch, World

__all__ = [
    "MODES",
    "SOLVERS",
    "AdaptResult",
    "Fapa",
    "FapaParams",
    "FapaProblem",
    "transition_weight",
]

log = logging.getLogger(__name__)

MODES = ("f-fapa", "v-fapa")
"""Adaptation modes: fixed patches (F-FAPA) or variable patches (V-FAPA)."""

SOLVERS: dict[str, tuple[str, ...]] = {
    "f-fapa": ("default", "sqp", "ipopt"),
    "v-fapa": ("default", "ipopt", "bonmin"),
}
"""Solver names per mode; ``"default"`` is the fastest exact one."""

FIELDS = ("x", "y", "z", "theta", "t_ds", "t_ss")
"""The adapted components of a footstep, in the order of the decision vector."""

_X, _Y, _Z, _TH, _DS, _SS = range(6)
_INF = math.inf
_CHECK_TOL = 1e-6
"""Tolerance of the independent checks of (12)–(14) and (13) [m, rad, s]."""
_SAME_TOL = 1e-7
"""A component that moved less than this counts as unchanged [m, rad, s]."""
_GEO_TOL = 1e-7
"""Largest slack of (12)/(14) accepted from a solver [m]."""
_FEAS_TOL = 1e-6
"""Largest slack of (21) accepted from a solver [m] (at most ε/2)."""
_ESCALATE = 2e-3
"""A least violation below this [m] is retried with a larger elastic weight..."""
_ESCALATE_FACTOR = 100.0
"""... this many times larger."""
_IPOPT_EXTRA: dict[str, Any] = {"ipopt.mu_init": 1e-3}
"""The start (the current plan) is close to the solution: a small barrier parameter."""
_RETIGHTEN = 3
"""Solves with (21) tightened by the exact check's deficit before giving up..."""
_RETIGHTEN_EXTRA = 5e-6
"""... plus this much [m]."""
_SQP_HESSIAN: dict[str, Any] = {"hessian_approximation": "limited-memory", "lbfgs_memory": 3}
"""Hessian of the SQP. The exact Lagrangian Hessian is strongly indefinite (the
bilinear footstep × timing terms of (21) times multipliers up to ρ) and its
convexifications let the QP subproblems fail; a Gauss-Newton Hessian (the
cost's) converges slowly when a multiplier is large; L-BFGS does best, and
keeps the QPs strictly convex for DAQP's dual active-set method."""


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
            a solution is accepted only with no violation (see the module
            docstring).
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


@dataclass(frozen=True, eq=False)
class FapaProblem:
    """One adaptation's NLP data (see :meth:`Fapa.build`).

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


# --------------------------------------------------------------------------- math


@dataclass(frozen=True)
class _Weights:
    """Constants of the exponentially weighted sums of eq. (9)."""

    dt: float
    samples: int  # P
    lam: float
    b: float  # (1 − λ)² / (ηδ)
    q_p: float  # Q(P)
    tail: float  # P λ^{P−1} / (1 − λ)
    total: float  # Σ α = Σ w = s_0 / δ
    eta_dt: float

    @classmethod
    def of(cls, params: MpcParams) -> _Weights:
        lam = math.exp(-params.eta * params.dt)
        p = params.P
        q_p = lam ** (p - 1) * (p * (1.0 - lam) + lam) / (1.0 - lam) ** 2
        return cls(
            dt=params.dt,
            samples=p,
            lam=lam,
            b=(1.0 - lam) ** 2 / (params.eta * params.dt),
            q_p=q_p,
            tail=p * lam ** (p - 1) / (1.0 - lam),
            total=(1.0 - lam) / (params.eta * params.dt),
            eta_dt=params.eta * params.dt,
        )


def _ramp_sum(v: Any, k: _Weights, ops: Any, exact: bool = True) -> Any:
    """Σ_{i=1}^{P} α_i max(iδ − v, 0), in closed form (numpy or casadi ``ops``).

    With ``exact`` the first sample after v is ⌊v/δ⌋ + 1 and the value is the
    sampled sum; without, the sample index v/δ is not rounded: the result is
    smooth in v, equal to the sampled sum when v is a multiple of δ, and the
    sampled sum is its linear interpolant in between (it lies above, by at
    most 4.5e-5 s for the paper's parameters, decaying as e^{−ηv}).
    """
    lam = k.lam
    vv = ops.fmin(v, k.samples * k.dt)
    index = ops.floor(vv / k.dt) if exact else vv / k.dt
    m = ops.fmin(ops.fmax(index, 0.0), k.samples - 1)
    lam_m = ops.exp(-k.eta_dt * m)
    s0 = k.b * lam_m / (1.0 - lam)  # Σ_{i>m} α_i
    q_m1 = lam_m * ((m + 1.0) * (1.0 - lam) + lam) / (1.0 - lam) ** 2
    s1 = k.b * (q_m1 - k.q_p + k.tail)  # Σ_{i>m} i α_i
    return k.dt * s1 - vv * s0


def _transition(u: Any, duration: Any, k: _Weights, ops: Any, exact: bool = True) -> Any:
    return (_ramp_sum(u, k, ops, exact) - _ramp_sum(u + duration, k, ops, exact)) / duration


def transition_weight(
    offset: float, duration: float, params: MpcParams, exact: bool = True
) -> float:
    """G(u, T): weight of one moving-box transition in the feasibility condition (9).

    G = Σ_{i=1}^{P} α_i clip((iδ − u)/T, 0, 1) with the weights α of the
    module docstring, i.e. the exponentially weighted sum (control horizon and
    anticipative tail) of the sampled sigmoid of a transition starting u after
    the current time and lasting T. Evaluated in closed form.

    Args:
        offset: u, start of the transition relative to the current time [s].
        duration: T, its duration (the double support) [s], > 0.
        params: the IS-MPC parameters.
        exact: the sampled sum (default); else its smooth interpolation in the
            timings, which the NLP uses (see the module docstring).
    """
    return float(_transition(offset, duration, _Weights.of(params), np, exact))


@dataclass(frozen=True, eq=False)
class _Polygon:
    """A patch's polygon with what the nearest-point queries need."""

    a: np.ndarray  # (V, 2) outward normals
    b: np.ndarray  # (V,)
    v0: np.ndarray  # (V, 2) vertices
    edges: np.ndarray  # (V, 2) v_{i+1} − v_i
    sq: np.ndarray  # (V,) squared edge lengths
    centroid: np.ndarray  # (2,)

    @classmethod
    def of(cls, patch: Patch) -> _Polygon:
        v0 = np.asarray(patch.vertices, dtype=float)
        edges = np.roll(v0, -1, axis=0) - v0
        return cls(patch.A, patch.b, v0, edges, np.einsum("ij,ij->i", edges, edges), patch.centroid)

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """The nearest point of the polygon to p (p itself inside) and its distance [m]."""
        if np.all(self.a @ p <= self.b):
            return p, 0.0
        d = p - self.v0
        s = np.clip((d[:, 0] * self.edges[:, 0] + d[:, 1] * self.edges[:, 1]) / self.sq, 0.0, 1.0)
        closest = self.v0 + s[:, None] * self.edges
        dist = np.hypot(closest[:, 0] - p[0], closest[:, 1] - p[1])
        i = int(np.argmin(dist))
        return closest[i], float(dist[i])


# --------------------------------------------------------------------------- NLP


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the process's standard output (file descriptor 1) for a while."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no usable stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
    finally:
        os.close(saved)


class _Symbols:
    """Named flat parameter symbols and their packing."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.sizes: dict[str, int] = {}
        self.syms: list[ca.SX] = []

    def add(self, name: str, size: int) -> ca.SX:
        s = ca.SX.sym(name, size)
        self.names.append(name)
        self.sizes[name] = size
        self.syms.append(s)
        return s

    def vector(self) -> ca.SX:
        return ca.vertcat(*self.syms)

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        parts = []
        for name in self.names:
            v = np.asarray(values[name], dtype=float).ravel()
            if v.size != self.sizes[name]:
                raise AssertionError(f"parameter {name}: size {v.size} != {self.sizes[name]}")
            parts.append(v)
        return np.concatenate(parts) if parts else np.zeros(0)


@dataclass
class _Nlp:
    """A built NLP: the solver(s) and its constant constraint bounds."""

    n: int
    tail: int
    minlp: bool
    symbols: _Symbols
    lbg: np.ndarray
    ubg: np.ndarray
    problem: dict[str, Any]
    solvers: dict[str, Any]
    n_options: int = 0
    gfun: Any = None
    free: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


class Fapa:
    """F-FAPA / V-FAPA for one robot, world and IS-MPC parametrization.

    Args:
        robot: gait parameters (kinematic region, bounds (12)–(13)).
        world: the patches.
        mpc_params: the IS-MPC parameters (δ, horizons, η, box).
        mode: ``"f-fapa"`` or ``"v-fapa"``.
        solver: one of ``SOLVERS[mode]``.
        params: FAPA parameters.

    Raises:
        InputError: unknown mode or solver (the message lists the valid ones).
    """

    def __init__(
        self,
        robot: RobotParams,
        world: World,
        mpc_params: MpcParams,
        mode: str = "f-fapa",
        solver: str = "default",
        params: FapaParams | None = None,
    ) -> None:
        if mode not in MODES:
            raise InputError(f"unknown FAPA mode {mode!r}; available: {', '.join(MODES)}")
        if solver not in SOLVERS[mode]:
            raise InputError(
                f"unknown {mode} solver {solver!r}; available: {', '.join(SOLVERS[mode])}"
            )
        self.robot = robot
        self.world = world
        self.mpc_params = mpc_params
        self.mode = mode
        self.solver = solver
        self.params = params if params is not None else FapaParams()
        if self.params.horizon < 1:
            raise InputError(f"FAPA horizon must be >= 1, got {self.params.horizon}")
        self._k = _Weights.of(mpc_params)
        self._row: StabilityRow = stability_row(mpc_params)
        self._offsets = mpc_params.dt * np.arange(1, mpc_params.P + 1)
        self._half = 0.5 * np.asarray(mpc_params.box, dtype=float)
        # Kinematic region per side: inward unit normals and offsets n·v.
        self._kin: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for side in ("left", "right"):
            v = robot.region_for(side)
            e = np.roll(v, -1, axis=0) - v
            nrm = np.stack([-e[:, 1], e[:, 0]], axis=1)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            self._kin[side] = (nrm, np.einsum("ij,ij->i", nrm, v))
        self._n_kin = int(np.asarray(robot.kinematic_region).shape[0])
        self._reach = float(np.max(np.linalg.norm(robot.kinematic_region, axis=1)))
        self._n_rows = max(len(p.b) for p in world.patches)
        verts = np.concatenate([p.vertices for p in world.patches])
        self._xy_lo = verts.min(axis=0) - 1.0
        self._xy_hi = verts.max(axis=0) + 1.0
        zs = [p.z for p in world.patches]
        self._z_lo, self._z_hi = min(zs) - 1.0, max(zs) + 1.0
        self._n_options = 1 + max((len(a) for a in world.adjacency), default=0)
        self._patch_dist = self._patch_distances()
        self._polygons = [_Polygon.of(p) for p in world.patches]
        # The same data as plain floats, for the independent checks.
        self._kin_rows = {
            side: ([tuple(map(float, r)) for r in nrm], [float(o) for o in off])
            for side, (nrm, off) in self._kin.items()
        }
        self._patch_rows = [
            (
                float(p.z),
                [(float(a[0]), float(a[1]), float(bb)) for a, bb in zip(p.A, p.b, strict=True)],
            )
            for p in world.patches
        ]
        self._cache: dict[tuple[int, int, bool], _Nlp] = {}
        self._patch_memo: dict[tuple[float, float, float], int] = {}

    # ------------------------------------------------------------------ helpers

    def _patch_distances(self) -> np.ndarray:
        """Distances [m] between the patches' polygons, (R, R)."""
        polys = [Polygon(p.vertices) for p in self.world.patches]
        n = len(polys)
        d = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1, n):
                d[i, j] = d[j, i] = polys[i].distance(polys[j])
        return d

    def _patch_of(self, f: Footstep) -> int:
        """The patch of a footstep (the one containing it at its height)."""
        key = (f.x, f.y, f.z)
        hit = self._patch_memo.get(key)
        if hit is not None:
            return hit
        if len(self._patch_memo) > 4096:
            self._patch_memo.clear()
        self._patch_memo[key] = k = self._find_patch(f)
        return k

    def _find_patch(self, f: Footstep) -> int:
        p = self.world.patch_at(np.array([f.x, f.y]), z=f.z, tol=1e-6)
        if p is None:
            p = self.world.nearest_patch(np.array([f.x, f.y]), z=f.z)
            log.debug("footstep at (%.3f, %.3f, %.3f) is off its patch", f.x, f.y, f.z)
        return p.index

    @staticmethod
    def _check_plans(plan: Plan, candidate: Plan) -> None:
        if len(plan.steps) != len(candidate.steps):
            raise PlanError(
                f"the candidate plan has {len(candidate.steps)} footsteps, the current one "
                f"{len(plan.steps)}: they must match"
            )
        for j, (a, b) in enumerate(zip(plan.steps, candidate.steps, strict=True)):
            if a.side != b.side:
                raise PlanError(
                    f"footstep {j}: side {a.side!r} in the plan, {b.side!r} in the candidate"
                )

    # ------------------------------------------------------------------ build

    def build(
        self,
        state: LipState,
        plan: Plan,
        candidate: Plan,
        t: float,
        patches: Sequence[int] | None = None,
    ) -> FapaProblem:
        """The NLP data of the adaptation at time t [s] (no solve).

        Args:
            state: measured LIP state (world frame).
            plan: the current plan (after previous overrides).
            candidate: the candidate plan (same footstep count and sides).
            t: time t_k [s].
            patches: patch of each footstep l+1 .. l+F' (default: the patches of
                the candidate footsteps; a footstep fixed by (20) keeps its own).

        Raises:
            PlanError: the plans do not match.
        """
        self._check_plans(plan, candidate)
        mp, b, fp = self.mpc_params, self.robot.bounds, self.params
        n_steps = len(plan.steps)
        phase = plan.phase_at(t)
        l = phase.step
        n = min(fp.horizon, n_steps - 1 - l) + 1
        sub = plan.steps[l : l + n]
        cur = np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in sub])
        cand = np.array(
            [[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in candidate.steps[l : l + n]]
        )
        starts = plan.start_times
        t_s = float(starts[l])
        tau = t - t_s
        lb = np.full((n, 6), -_INF)
        ub = np.full((n, 6), _INF)
        lb[:, _X], ub[:, _X] = self._xy_lo[0], self._xy_hi[0]
        lb[:, _Y], ub[:, _Y] = self._xy_lo[1], self._xy_hi[1]
        lb[:, _DS], ub[:, _DS] = b.t_ds_min, b.t_ds_max
        lb[:, _SS], ub[:, _SS] = b.t_ss_min, b.t_ss_max

        def fix(i: int, c: int) -> None:
            lb[i, c] = ub[i, c] = cur[i, c]

        for c in (_X, _Y, _Z, _TH):  # (18)
            fix(0, c)
        in_ss = not phase.in_double_support
        if in_ss:  # (19)
            fix(0, _DS)
            lo = max(b.t_ss_min, tau + mp.dt - cur[0, _DS])
            if lo > b.t_ss_max:
                fix(0, _SS)
            else:
                lb[0, _SS] = lo
        else:
            lo = max(b.t_ds_min, tau + mp.dt)
            if lo > b.t_ds_max:
                fix(0, _DS)
            else:
                lb[0, _DS] = lo
        if l + n - 1 == n_steps - 1:  # the final standing phase keeps its duration
            fix(n - 1, _SS)
        remaining = t_s + sub[0].duration - t
        fixed = [False] * (n - 1)
        if n > 1 and remaining < fp.t_change:  # (20)
            fixed[0] = True
            for c in range(6):
                fix(1, c)

        cand_patches = tuple(self._patch_of(f) for f in candidate.steps[l + 1 : l + n])
        if patches is None:
            chosen = tuple(
                self._patch_of(sub[i + 1]) if fixed[i] else cand_patches[i] for i in range(n - 1)
            )
        else:
            chosen = tuple(int(k) for k in patches)
            if len(chosen) != n - 1:
                raise InputError(
                    f"expected {n - 1} patches (footsteps {l + 1}..{l + n - 1}), got {len(chosen)}"
                )
        if self.mode == "f-fapa" or self.solver != "bonmin":
            for i, k in enumerate(chosen):  # (14): the height of the patch
                if not fixed[i]:
                    lb[i + 1, _Z] = ub[i + 1, _Z] = self.world.patches[k].z
        else:
            for i in range(n - 1):
                if not fixed[i]:
                    lb[i + 1, _Z], ub[i + 1, _Z] = self._z_lo, self._z_hi

        # Later footsteps that can start within the preview: shortest timings.
        horizon = mp.P * mp.dt
        u_next = -tau + float(np.sum(lb[:, _DS] + lb[:, _SS]))
        tail = 0
        j = l + n
        while j < n_steps and u_next < horizon + 1e-9:
            tail += 1
            u_next += plan.steps[j].duration
            j += 1

        values = self._values(state, plan, l, n, tail, tau, cand)
        values.update(self._patch_values(chosen, n))
        lbx = lb.T.ravel()
        ubx = ub.T.ravel()
        x0 = np.clip(cur.T.ravel(), lbx, ubx)
        problem = FapaProblem(
            t=t,
            l=l,
            n=n,
            tail=tail,
            state=state,
            plan=plan,
            current=cur,
            candidate=cand,
            lbx=lbx,
            ubx=ubx,
            x0=x0,
            values=values,
            patches=chosen,
            candidate_patches=cand_patches,
            fixed=tuple(fixed),
            in_double_support=not in_ss,
        )
        return self._project_guess(problem)

    def _values(
        self, state: LipState, plan: Plan, l: int, n: int, tail: int, tau: float, cand: np.ndarray
    ) -> dict[str, np.ndarray]:
        mp, k = self.mpc_params, self._k
        n_steps = len(plan.steps)
        sup = plan.steps[l]
        origin = sup.position
        x0 = frame_state(state, origin, sup.theta, mp.rest_height)
        cu = x0[:, 0] + x0[:, 1] / mp.eta
        xz = x0[:, 2]
        c, s = math.cos(sup.theta), math.sin(sup.theta)
        a_prev = plan.anchor(l - 1)
        d = a_prev - origin
        a_loc = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        # Eq. (9) reads |base − Σ_j Δa_j G_j| ≤ W d/2 per axis (W = Σ w), with the
        # framed state entering only through base (capture point, ZMP) and the
        # box held at anchor l − 1 before the transitions of steps l, l+1, ...
        base = cu - (1.0 - k.total) * xz - k.total * a_loc
        later = plan.steps[l + n : l + n + tail]
        durations = np.array([f.duration for f in later])
        kin_n = np.zeros((max(n - 1, 0), self._n_kin, 2))
        kin_c = np.zeros((max(n - 1, 0), self._n_kin))
        for i in range(1, n):
            kin_n[i - 1], kin_c[i - 1] = self._kin[plan.steps[l + i].side]
        return {
            "base": base,
            "rot": np.array([c, s]),
            "u0": np.array([-tau]),
            "a_prev": a_prev,
            "p_prev": plan.steps[l - 1].position,
            "mu": np.array([0.5 if l + i == n_steps - 1 else 0.0 for i in range(n)]),
            "tail_pos": np.array([f.position for f in later]).reshape(tail, 3),
            "tail_tds": np.array([f.t_ds for f in later]),
            "tail_off": np.concatenate([[0.0], np.cumsum(durations)[:-1]]) if tail else np.zeros(0),
            "tail_mu": np.array([0.5 if l + n + i == n_steps - 1 else 0.0 for i in range(tail)]),
            "cand": cand.T.ravel(),
            "kin_n": kin_n,
            "kin_c": kin_c,
        }

    def _patch_values(self, chosen: Sequence[int], n: int) -> dict[str, np.ndarray]:
        rows = self._n_rows
        a = np.zeros((max(n - 1, 0), rows, 2))
        bb = np.ones((max(n - 1, 0), rows))
        for i, kk in enumerate(chosen):
            p = self.world.patches[kk]
            a[i, : len(p.b)] = p.A
            bb[i, : len(p.b)] = p.b
        return {"patch_a": a, "patch_b": bb}

    def _project_guess(self, problem: FapaProblem) -> FapaProblem:
        """Initial guess: the current plan, each free footstep moved into its patch."""
        x0 = problem.x0.copy()
        n = problem.n
        for i, kk in enumerate(problem.patches):
            if problem.fixed[i]:
                continue
            xy = np.array([x0[i + 1], x0[n + i + 1]])
            q, _ = self._polygons[kk].nearest(xy)
            if q is not xy:  # moved: a little inside, strictly feasible for (14)
                gap = self._polygons[kk].centroid - q
                q = q + 1e-4 * gap / max(float(np.linalg.norm(gap)), 1e-9)
                x0[i + 1], x0[n + i + 1] = q
        return replace(problem, x0=np.clip(x0, problem.lbx, problem.ubx))

    def with_patches(self, problem: FapaProblem, patches: Sequence[int]) -> FapaProblem:
        """The same adaptation with footsteps l+1 .. l+F' assigned to other patches."""
        chosen = tuple(int(k) for k in patches)
        lbx, ubx = problem.lbx.copy(), problem.ubx.copy()
        n = problem.n
        for i, kk in enumerate(chosen):
            if not problem.fixed[i]:
                lbx[2 * n + i + 1] = ubx[2 * n + i + 1] = self.world.patches[kk].z
        values = dict(problem.values)
        values.update(self._patch_values(chosen, n))
        x0 = np.clip(problem.current.T.ravel(), lbx, ubx)
        out = replace(problem, lbx=lbx, ubx=ubx, x0=x0, values=values, patches=chosen)
        return self._project_guess(out)

    # ------------------------------------------------------------------ NLP build

    def _nlp(self, n: int, tail: int, minlp: bool) -> _Nlp:
        key = (n, tail, minlp)
        if key not in self._cache:
            t0 = time.perf_counter()
            self._cache[key] = self._build_nlp(n, tail, minlp)
            log.debug("built FAPA NLP %s in %.1f ms", key, 1e3 * (time.perf_counter() - t0))
        return self._cache[key]

    def _solver(self, nlp: _Nlp, name: str) -> Any:
        """The CasADi solver ``name`` of a built NLP, created on first use."""
        if name not in nlp.solvers:
            t0 = time.perf_counter()
            if name == "bonmin":
                n_cont = nlp.free.size + 3 + nlp.n - 1
                nlp.solvers[name] = self._make_bonmin(
                    nlp.problem, n_cont, (nlp.n - 1) * nlp.n_options
                )
            elif name == "ipopt":
                nlp.solvers[name] = self._make_ipopt(nlp.problem)
            else:
                nlp.solvers[name] = self._make_sqp(nlp.problem)
            log.debug(
                "created %s for FAPA NLP (%d, %d) in %.1f ms",
                name,
                nlp.n,
                nlp.tail,
                1e3 * (time.perf_counter() - t0),
            )
        return nlp.solvers[name]

    def prepare(self, plan: Plan) -> int:
        """Build ahead of time every NLP an adaptation along ``plan`` can need.

        Otherwise each is built on first use (tens of milliseconds each).

        Returns:
            The number of NLPs built.
        """
        mp, b, fp = self.mpc_params, self.robot.bounds, self.params
        n_steps = len(plan.steps)
        durations = [f.duration for f in plan.steps]
        shortest = b.t_ds_min + b.t_ss_min
        keys: set[tuple[int, int]] = set()
        for l in range(1, n_steps):
            n = min(fp.horizon, n_steps - 1 - l) + 1
            u = (n - 1) * shortest  # the next footstep's earliest start (t_k at t_s^l)
            tail, j = 0, l + n
            while j < n_steps and u < mp.P * mp.dt + 1e-9:
                tail, u, j = tail + 1, u + durations[j], j + 1
            keys.update((n, k) for k in range(tail + 1))
        names = {"sqp": ["sqp"], "ipopt": ["ipopt"], "default": ["sqp", "ipopt"]}
        built = 0
        for n, tail in sorted(keys):
            if self.solver == "bonmin":
                self._solver(self._nlp(n, tail, True), "bonmin")
                built += 1
            for name in names.get(self.solver, ["ipopt"]):
                self._solver(self._nlp(n, tail, False), name)
            built += 1
        return built

    def _build_nlp(self, n: int, tail: int, minlp: bool) -> _Nlp:
        fp, b, k = self.params, self.robot.bounds, self._k
        sym = _Symbols()
        # Decision variables: the components that can change. The pose of
        # footstep l (18) and, with fixed patches, the heights (14) are
        # parameters; the other fixed components are variables with equal bounds.
        fixed = {c * n for c in (_X, _Y, _Z, _TH)}
        if not minlp:
            fixed |= {_Z * n + i for i in range(1, n)}
        free = np.array([k for k in range(6 * n) if k not in fixed], dtype=int)
        v = ca.SX.sym("v", free.size)
        known = sym.add("known", 6 * n)
        slot = {int(k): j for j, k in enumerate(free)}
        w = ca.vertcat(*(v[slot[k]] if k in slot else known[k] for k in range(6 * n)))
        xs, ys, zs, th, ds, ss = (w[c * n : (c + 1) * n] for c in range(6))
        base = sym.add("base", 3)
        rot = sym.add("rot", 2)
        u0 = sym.add("u0", 1)
        a_prev = sym.add("a_prev", 3)
        p_prev = sym.add("p_prev", 3)
        mu = sym.add("mu", n)
        tail_pos = sym.add("tail_pos", 3 * tail)
        tail_tds = sym.add("tail_tds", tail)
        tail_off = sym.add("tail_off", tail)
        tail_mu = sym.add("tail_mu", tail)
        cand = sym.add("cand", 6 * n)
        rho = sym.add("rho", 1)
        nk = self._n_kin
        kin_n = sym.add("kin_n", (n - 1) * nk * 2)
        kin_c = sym.add("kin_c", (n - 1) * nk)
        rows = self._n_rows
        n_opt = self._n_options if minlp else 1
        if minlp:
            opt_a = sym.add("opt_a", (n - 1) * n_opt * rows * 2)
            opt_b = sym.add("opt_b", (n - 1) * n_opt * rows)
            opt_z = sym.add("opt_z", (n - 1) * n_opt)
            opt_hat = sym.add("opt_hat", (n - 1) * n_opt)
            opt_missing = sym.add("opt_missing", n - 1)
            bins = ca.SX.sym("b", (n - 1) * n_opt)
        else:
            patch_a = sym.add("patch_a", (n - 1) * rows * 2)
            patch_b = sym.add("patch_b", (n - 1) * rows)

        weights = fp.weights
        cost: Any = 0
        for c in range(6):
            cost += weights[c] * ca.sumsqr(w[c * n : (c + 1) * n] - cand[c * n : (c + 1) * n])

        g: list[ca.SX] = []
        lbg: list[float] = []
        ubg: list[float] = []

        def add(expr: ca.SX, lo: float, hi: float) -> None:
            g.append(expr)
            lbg.append(lo)
            ubg.append(hi)

        # Elastic slacks: e[0:3] of (21) per axis, e[3 + i - 1] of the kinematic
        # and patch constraints of footstep i (penalized by ρ: zero when feasible).
        slack = ca.SX.sym("e", 3 + n - 1)

        # Kinematic region (12) in the frame of the previous footstep, height and yaw.
        for i in range(1, n):
            dx, dy = xs[i] - xs[i - 1], ys[i] - ys[i - 1]
            c_, s_ = ca.cos(th[i - 1]), ca.sin(th[i - 1])
            lx, ly = c_ * dx + s_ * dy, -s_ * dx + c_ * dy
            for r in range(nk):
                o = ((i - 1) * nk + r) * 2
                row = kin_n[o] * lx + kin_n[o + 1] * ly - kin_c[(i - 1) * nk + r]
                add(row + slack[3 + i - 1], 0.0, _INF)
            if minlp:  # with fixed patches the heights are known: see _impossible
                add(zs[i] - zs[i - 1], b.dz_min, b.dz_max)
            add(th[i] - th[i - 1], b.dtheta_min, b.dtheta_max)

        # Patches: (14), or (16)-(17) with big-M.
        if minlp:
            mm = fp.big_m
            for i in range(1, n):
                for o in range(n_opt):
                    io = (i - 1) * n_opt + o
                    relax = mm * (1 - bins[io])
                    for r in range(rows):
                        q = (io * rows + r) * 2
                        row = opt_a[q] * xs[i] + opt_a[q + 1] * ys[i] - opt_b[io * rows + r]
                        add(row - relax - slack[3 + i - 1], -_INF, 0.0)
                    add(zs[i] - opt_z[io] - relax, -_INF, 0.0)
                    add(-zs[i] + opt_z[io] - relax, -_INF, 0.0)
                add(ca.sum1(bins[(i - 1) * n_opt : i * n_opt]), 1.0, 1.0)
            cost += fp.w_b * (ca.sumsqr(opt_hat - bins) + ca.sum1(opt_missing))
        else:
            for i in range(1, n):
                for r in range(rows):
                    q = ((i - 1) * rows + r) * 2
                    row = patch_a[q] * xs[i] + patch_a[q + 1] * ys[i] - patch_b[(i - 1) * rows + r]
                    add(row - slack[3 + i - 1], -_INF, 0.0)

        # Gait feasibility (21).
        cr, sr = rot[0], rot[1]

        def local(v: Any) -> list[Any]:
            return [cr * v[0] + sr * v[1], -sr * v[0] + cr * v[1], v[2]]

        pos = [ca.vertcat(xs[i], ys[i], zs[i]) for i in range(n)]
        prev_p = p_prev
        prev_a = a_prev
        u = u0[0]
        acc: list[Any] = [0, 0, 0]
        for i in range(n):
            a_i = (1 - mu[i]) * pos[i] + mu[i] * prev_p
            gw = _transition(u, ds[i], k, ca, exact=False)
            dl = local(a_i - prev_a)
            for ax in range(3):
                acc[ax] += dl[ax] * gw
            prev_p, prev_a = pos[i], a_i
            u = u + ds[i] + ss[i]
        for j in range(tail):
            p_j = tail_pos[3 * j : 3 * j + 3]
            a_j = (1 - tail_mu[j]) * p_j + tail_mu[j] * prev_p
            gw = _transition(u + tail_off[j], tail_tds[j], k, ca, exact=False)
            dl = local(a_j - prev_a)
            for ax in range(3):
                acc[ax] += dl[ax] * gw
            prev_p, prev_a = p_j, a_j
        feas = [base[ax] - acc[ax] for ax in range(3)]
        for ax in range(3):  # the bounds ±(W d/2 − ε) are set per solve
            add(feas[ax] + slack[ax], -_INF, _INF)
            add(feas[ax] - slack[ax], -_INF, _INF)
        cost += rho[0] * ca.sum1(slack)

        p = sym.vector()
        x = ca.vertcat(v, slack, bins) if minlp else ca.vertcat(v, slack)
        nlp = {"x": x, "p": p, "f": cost, "g": ca.vertcat(*g)}
        gfun = ca.Function("feas", [v, p], [ca.vertcat(*feas)])
        return _Nlp(
            n=n,
            tail=tail,
            minlp=minlp,
            symbols=sym,
            lbg=np.array(lbg),
            ubg=np.array(ubg),
            problem=nlp,
            solvers={},
            n_options=n_opt,
            gfun=gfun,
            free=free,
        )

    def _make_ipopt(self, nlp: dict[str, Any]) -> Any:
        opts: dict[str, Any] = {
            "print_time": False,
            "show_eval_warnings": False,
            "error_on_fail": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.params.max_iter,
            "ipopt.tol": 1e-8,
            "ipopt.constr_viol_tol": 1e-8,
        }
        opts.update(_IPOPT_EXTRA)
        if self.params.max_time is not None:
            opts["ipopt.max_wall_time"] = float(self.params.max_time)
        return ca.nlpsol("ffapa_ipopt", "ipopt", nlp, opts)

    def _make_sqp(self, nlp: dict[str, Any]) -> Any:
        opts: dict[str, Any] = {
            "print_time": False,
            "show_eval_warnings": False,
            "error_on_fail": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "max_iter": self.params.max_iter,
            "max_iter_ls": 3,
            "tol_pr": 1e-8,
            "tol_du": 1e-6,
            "qpsol": "daqp",
            "qpsol_options": {"error_on_fail": False},
        }
        opts.update(_SQP_HESSIAN)
        if opts.get("hess_lag") == "gauss-newton":
            x, p = nlp["x"], nlp["p"]
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", nlp["g"].shape[0])
            hess = ca.triu(ca.hessian(nlp["f"], x)[0] * lam_f)
            opts["hess_lag"] = ca.Function(
                "ffapa_hess", [x, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"]
            )
        return ca.nlpsol("ffapa_sqp", "sqpmethod", nlp, opts)

    def _make_bonmin(self, nlp: dict[str, Any], n_cont: int, n_bin: int) -> Any:
        opts: dict[str, Any] = {
            "print_time": False,
            "show_eval_warnings": False,
            "error_on_fail": False,
            "discrete": [False] * n_cont + [True] * n_bin,
            "bonmin.print_level": 0,
            "bonmin.bb_log_level": 0,
            "bonmin.nlp_log_level": 0,
            "bonmin.fp_log_level": 0,
            "bonmin.lp_log_level": 0,
            "bonmin.milp_log_level": 0,
            "bonmin.oa_log_level": 0,
            "bonmin.sb": "yes",
            "bonmin.tol": 1e-8,
            "bonmin.constr_viol_tol": 1e-8,
        }
        if self.params.max_time is not None:
            opts["bonmin.time_limit"] = float(self.params.max_time)
        return ca.nlpsol("vfapa_bonmin", "bonmin", nlp, opts)

    # ------------------------------------------------------------------ solve

    def adapt(self, state: LipState, plan: Plan, candidate: Plan, t: float) -> AdaptResult:
        """Adapt the subplan at time t [s]; never raises on solver failure.

        F-FAPA solves one NLP. V-FAPA with ``"bonmin"`` solves the MINLP; with
        ``"default"`` / ``"ipopt"`` it enumerates the patch assignments (each
        footstep l+1 .. l+F' on its candidate patch or one adjacent to it),
        each an F-FAPA solve, in order of a lower bound on their cost: 2 w_b per
        changed footstep plus, per footstep, the weighted squared distance of
        its candidate to the patch (position and height). Assignments that are
        kinematically impossible (a height change outside the bounds, or
        patches farther apart than the kinematic region reaches) are skipped;
        the enumeration stops when the bound reaches the best verified cost.

        Args:
            state: measured LIP state (world frame).
            plan: the current plan (after previous overrides).
            candidate: the candidate plan (same footstep count and sides).
            t: time t_k [s].

        Raises:
            PlanError: the plans do not match.
        """
        t0 = time.perf_counter()
        problem = self.build(state, plan, candidate, t)
        if self.mode == "f-fapa":
            res = self.solve(problem)
        elif self.solver == "bonmin":
            res = self._solve_bonmin(problem)
        else:
            res = self._enumerate(problem, t0)
        return replace(res, solve_time=time.perf_counter() - t0)

    def solve(self, problem: FapaProblem, solver: str | None = None) -> AdaptResult:
        """Solve one F-FAPA problem (the patches of ``problem``).

        Never raises on solver failure (``found=False`` with the reason).

        Args:
            problem: from :meth:`build` (or :meth:`with_patches`).
            solver: ``"default"``, ``"sqp"`` or ``"ipopt"`` (default: this
                instance's F-FAPA solver; ``"default"`` for V-FAPA enumeration,
                ``"ipopt"`` for its ipopt variant).

        Raises:
            InputError: unknown solver name.
        """
        t0 = time.perf_counter()
        if solver is None:
            solver = self.solver if self.mode == "f-fapa" else "default"
            solver = "ipopt" if self.solver == "ipopt" else solver
        name = solver
        if name not in SOLVERS["f-fapa"]:
            raise InputError(
                f"unknown F-FAPA solver {name!r}; available: {', '.join(SOLVERS['f-fapa'])}"
            )
        impossible = self._impossible(problem)
        if impossible:
            return self._failure(problem, f"infeasible: {impossible}", 0, t0)
        solves = 0
        statuses: list[str] = []
        fp = self.params
        for attempt in ("sqp", "ipopt") if name == "default" else (name,):
            tighten = np.zeros(3)
            rho = fp.elastic_weight
            x, slack, status, success = self._run(problem, attempt, rho, tighten)
            solves += 1
            violation = self._violation(slack)
            if success and 0.0 < violation < _ESCALATE:
                # Barely infeasible: a multiplier may exceed ρ. Retry with a
                # much larger weight from there.
                rho *= _ESCALATE_FACTOR
                x, slack, status, success = self._run(problem, attempt, rho, tighten, x)
                solves += 1
                violation = self._violation(slack)
            statuses.append(f"{attempt}: {status}")
            if not success:
                continue  # the next solver, if any
            if violation > 0.0:
                which = "(21)" if np.argmax(slack) < 3 else "(12)/(14)"
                statuses[-1] += (
                    f"; infeasible: least violation {violation:.2e} m, largest on {which}"
                )
                return self._failure(problem, "; ".join(statuses), solves, t0)
            for k in range(_RETIGHTEN + 1):
                steps = self._subplan(problem, x)
                why, margins = self.check(problem, steps)
                if not why:
                    if k:
                        statuses[-1] += f"; (21) tightened by {np.max(tighten):.1e} m"
                    return self._result(problem, steps, margins, "; ".join(statuses), solves, t0)
                if margins is None or k == _RETIGHTEN:
                    break  # not the feasibility margin (no tightening helps), or given up
                # The smooth form of (21) was optimistic by this much: tighten.
                tighten = tighten + np.maximum(-margins, 0.0) + _RETIGHTEN_EXTRA
                x, slack, status, success = self._run(problem, attempt, rho, tighten, x)
                solves += 1
                violation = self._violation(slack)
                if not success or violation > 0.0:
                    why = f"{status} after tightening (violation {violation:.2e} m)"
                    break
            statuses[-1] += f"; rejected: {why}"
        return self._failure(problem, "; ".join(statuses), solves, t0)

    def _run(
        self,
        problem: FapaProblem,
        name: str,
        rho: float,
        tighten: np.ndarray,
        x0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, str, bool]:
        """One NLP solve: (decision vector, elastic slacks [m], status, success).

        Args:
            problem: the problem.
            name: ``"sqp"`` or ``"ipopt"``.
            rho: weight of the elastic slacks [1/m].
            tighten: (3,) extra margin inside (21) per axis [m].
            x0: initial guess (default: the problem's).
        """
        nlp = self._nlp(problem.n, problem.tail, False)
        solver = self._solver(nlp, name)
        guess = problem.x0 if x0 is None else x0
        values = dict(problem.values)
        values["rho"] = np.array([rho])
        values["known"] = guess
        p = nlp.symbols.pack(values)
        free = nlp.free
        lbg, ubg, slack0 = self._feasibility_rows(nlp, guess[free], p, tighten)
        n_e = slack0.size
        try:
            sol = solver(
                x0=np.concatenate([guess[free], slack0]),
                p=p,
                lbx=np.concatenate([problem.lbx[free], np.zeros(n_e)]),
                ubx=np.concatenate([problem.ubx[free], np.full(n_e, _INF)]),
                lbg=lbg,
                ubg=ubg,
            )
        except RuntimeError as exc:  # a solver-internal error
            return guess, np.full(n_e, _INF), f"error: {exc}", False
        try:
            stats = solver.stats()
        except RuntimeError:  # no status recorded (e.g. a failed QP subproblem)
            return guess, np.full(n_e, _INF), "solver failure", False
        x = np.asarray(sol["x"]).ravel()
        full = guess.copy()
        full[free] = x[: free.size]
        status = str(stats.get("return_status", ""))
        # A vanishing SQP step means the QP model is stationary: converged.
        success = bool(stats["success"]) or status == "Search_Direction_Becomes_Too_Small"
        return full, x[free.size : free.size + n_e], status, success

    def _violation(self, slack: np.ndarray) -> float:
        """The largest elastic slack [m] if it exceeds its tolerance, else 0.

        The slacks of (21) may reach min(ε/2, 1 µm) (the plan is then still at
        least ε/2 inside the region); those of (12)/(14) the solver's tolerance.
        """
        feas = float(np.max(slack[:3]))
        geo = float(np.max(slack[3:], initial=0.0))
        if feas > min(0.5 * self.params.margin, _FEAS_TOL) or geo > _GEO_TOL:
            return max(feas, geo)
        return 0.0

    def _feasibility_rows(
        self, nlp: _Nlp, guess: np.ndarray, p: np.ndarray, tighten: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constraint bounds with (21) set, and the slacks that make ``guess`` feasible."""
        bound = self._k.total * self._half - self.params.margin - tighten
        q = np.asarray(nlp.gfun(guess, p)).ravel()
        lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
        lbg[-6::2] = -bound  # rows q + e ≥ −bound
        ubg[-5::2] = bound  # rows q − e ≤ bound
        slack0 = np.zeros(3 + nlp.n - 1)
        slack0[:3] = np.maximum(np.abs(q) - bound, 0.0)
        return lbg, ubg, slack0

    def _impossible(self, problem: FapaProblem, patches: Sequence[int] | None = None) -> str:
        """Why a patch sequence admits no kinematically valid subplan ('' if it may).

        A height change outside the bounds (12), or consecutive patches (the
        first: the current footstep) farther apart than the kinematic region
        reaches.
        """
        b = self.robot.bounds
        prev_z = problem.current[0, _Z]
        prev_xy = problem.current[0, :2]
        prev_patch = -1
        for i, kk in enumerate(problem.patches if patches is None else patches):
            patch = self.world.patches[kk]
            z = problem.current[i + 1, _Z] if problem.fixed[i] else patch.z
            dz = z - prev_z
            if not b.dz_min - _CHECK_TOL <= dz <= b.dz_max + _CHECK_TOL:
                return f"height change {dz:+.3f} m to patch {kk} (footstep {problem.l + i + 1})"
            if prev_patch < 0:
                reach = self._polygons[kk].nearest(prev_xy)[1]
            else:
                reach = float(self._patch_dist[prev_patch, kk])
            if reach > self._reach + _CHECK_TOL:
                return f"patch {kk} out of reach (footstep {problem.l + i + 1})"
            prev_z, prev_patch = z, kk
        return ""

    def _subplan(self, problem: FapaProblem, x: np.ndarray) -> tuple[Footstep, ...]:
        n = problem.n
        x = x[: 6 * n].copy()
        same = problem.lbx == problem.ubx
        x[same] = problem.lbx[same]  # exactly the fixed values
        vals = x.reshape(6, n).T
        sides = [f.side for f in problem.plan.steps[problem.l : problem.l + n]]
        return tuple(
            Footstep(
                float(vals[i, _X]),
                float(vals[i, _Y]),
                float(vals[i, _Z]),
                float(vals[i, _TH]),
                float(vals[i, _DS]),
                float(vals[i, _SS]),
                sides[i],
            )
            for i in range(n)
        )

    def _cost(
        self, problem: FapaProblem, steps: Sequence[Footstep], patches: Sequence[int]
    ) -> float:
        vals = np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in steps])
        cost = float(np.sum(self.params.weights * (vals - problem.candidate) ** 2))
        if self.mode == "v-fapa":
            changed = sum(a != c for a, c in zip(patches, problem.candidate_patches, strict=True))
            cost += 2.0 * self.params.w_b * changed
        return cost

    def check(
        self, problem: FapaProblem, subplan: Sequence[Footstep]
    ) -> tuple[str, np.ndarray | None]:
        """Verify an adapted subplan independently of the NLP.

        Checks the timing bounds (13) (fixed entries unchanged), the kinematic
        region (12) with the height and yaw bounds, the patches (14) of
        ``problem``, that the phase at t_k is unchanged, and eq. (9) — the exact
        sampled feasibility region, :func:`fapa.mpc.feasibility_from` — of the
        IS-MPC problem of the overridden plan at t_k (the frame and box centres
        of :func:`fapa.mpc.build_problem`).

        Returns:
            ('' or why it fails, the per-axis margins of (9) [m], or None when
            a check before (9) fails).
        """
        # Plain floats: a handful of values, where numpy costs more than it saves.
        b, n, tol, l = self.robot.bounds, problem.n, _CHECK_TOL, problem.l
        rows = [(f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss) for f in subplan]
        if not all(math.isfinite(v) for r in rows for v in r):
            return "non-finite values", None
        lbx, ubx = problem.lbx, problem.ubx
        for k in problem.fixed_entries:
            if abs(rows[k % n][k // n] - lbx[k]) > 1e-12:
                return "a fixed component changed", None
        last = len(problem.plan.steps) - 1
        for i, r in enumerate(rows):
            ds_free = lbx[_DS * n + i] != ubx[_DS * n + i]
            ss_free = lbx[_SS * n + i] != ubx[_SS * n + i] and l + i != last
            if (ds_free and not b.t_ds_min - tol <= r[_DS] <= b.t_ds_max + tol) or (
                ss_free and not b.t_ss_min - tol <= r[_SS] <= b.t_ss_max + tol
            ):
                return f"footstep {l + i}: timing ({r[_DS]:.4f}, {r[_SS]:.4f}) s outside (13)", None
        for i in range(1, n):
            prev, r = rows[i - 1], rows[i]
            c, s_ = math.cos(prev[_TH]), math.sin(prev[_TH])
            dx, dy = r[_X] - prev[_X], r[_Y] - prev[_Y]
            lx, ly = c * dx + s_ * dy, -s_ * dx + c * dy
            for (nx, ny), off in zip(*self._kin_rows[subplan[i].side], strict=True):
                if nx * lx + ny * ly - off < -tol:
                    return f"footstep {l + i}: outside the kinematic region (12)", None
            if not b.dz_min - tol <= r[_Z] - prev[_Z] <= b.dz_max + tol:
                return f"footstep {l + i}: height change outside (12)", None
            if not b.dtheta_min - tol <= r[_TH] - prev[_TH] <= b.dtheta_max + tol:
                return f"footstep {l + i}: yaw change outside (12)", None
            if problem.fixed[i - 1]:
                continue
            k = problem.patches[i - 1]
            z_patch, edges = self._patch_rows[k]
            if abs(r[_Z] - z_patch) > tol or any(
                ax * r[_X] + ay * r[_Y] > bb + tol for ax, ay, bb in edges
            ):
                return f"footstep {l + i}: off patch {k} (14)", None
        new = problem.plan.override(l, subplan)
        phase = new.phase_at(problem.t)
        if phase.step != l or phase.in_double_support != problem.in_double_support:
            return "the current phase would end in the past", None
        margins = self._mpc_margins(problem.state, new, problem.t)
        if float(np.min(margins)) < 0.0:
            return (
                f"IS-MPC infeasible on the adapted plan (margin {np.min(margins):.2e} m)",
                margins,
            )
        return "", margins

    def _mpc_margins(self, state: LipState, plan: Plan, t: float) -> np.ndarray:
        """Margins (3,) [m] of eq. (9) of the IS-MPC problem at t (as :func:`build_problem`)."""
        mp = self.mpc_params
        support = plan.support_footstep(t)
        origin, yaw = support.position, support.theta
        x0 = frame_state(state, origin, yaw, mp.rest_height)
        world_c = plan.box_centres(t + self._offsets)
        c, s = math.cos(yaw), math.sin(yaw)
        centres = np.empty_like(world_c)
        dx, dy = world_c[:, 0] - origin[0], world_c[:, 1] - origin[1]
        centres[:, 0] = c * dx + s * dy
        centres[:, 1] = -s * dx + c * dy
        centres[:, 2] = world_c[:, 2] - origin[2]
        return np.asarray(feasibility_from(x0, centres, mp, self._row).margins)

    def _result(
        self,
        problem: FapaProblem,
        steps: tuple[Footstep, ...],
        margins: np.ndarray | None,
        status: str,
        solves: int,
        t0: float,
    ) -> AdaptResult:
        """A verified solution."""
        vals = np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in steps])
        adapted = bool(np.max(np.abs(vals - problem.current)) > _SAME_TOL)
        return AdaptResult(
            found=True,
            l=problem.l,
            subplan=steps,
            cost=self._cost(problem, steps, problem.patches),
            solve_time=time.perf_counter() - t0,
            status=status,
            patches=problem.patches,
            adapted=adapted,
            solves=solves,
            margin=math.nan if margins is None else float(np.min(margins)),
        )

    def _failure(self, problem: FapaProblem, status: str, solves: int, t0: float) -> AdaptResult:
        sub = problem.plan.steps[problem.l : problem.l + problem.n]
        return AdaptResult(
            found=False,
            l=problem.l,
            subplan=sub,
            cost=math.nan,
            solve_time=time.perf_counter() - t0,
            status=status,
            patches=problem.patches,
            adapted=False,
            solves=solves,
        )

    # ------------------------------------------------------------------ V-FAPA

    def options(self, problem: FapaProblem) -> list[list[int]]:
        """Patches each footstep l+1 .. l+F' may be assigned to (candidate's first)."""
        out = []
        for i, kk in enumerate(problem.candidate_patches):
            if problem.fixed[i]:
                out.append([problem.patches[i]])
            else:
                out.append([kk, *self.world.adjacent(kk)])
        return out

    def _lower_bounds(
        self, problem: FapaProblem, options: list[list[int]]
    ) -> list[dict[int, float]]:
        fp = self.params
        w_xy = min(fp.w_x, fp.w_y)
        out = []
        for i, opts in enumerate(options):
            cand = problem.candidate[i + 1]
            d: dict[int, float] = {}
            for kk in opts:
                if problem.fixed[i]:
                    d[kk] = 0.0  # constant; counted in the exact cost
                    continue
                p = self.world.patches[kk]
                dist = self._polygons[kk].nearest(cand[:2])[1]
                d[kk] = (
                    (2.0 * fp.w_b if kk != problem.candidate_patches[i] else 0.0)
                    + w_xy * dist**2
                    + fp.w_z * (cand[_Z] - p.z) ** 2
                )
            out.append(d)
        return out

    def _enumerate(self, problem: FapaProblem, t0: float) -> AdaptResult:
        fp = self.params
        inner = "ipopt" if self.solver == "ipopt" else "default"
        options = self.options(problem)
        bounds = self._lower_bounds(problem, options)
        combos = []
        for combo in itertools.product(*options):
            lb = sum(bounds[i][kk] for i, kk in enumerate(combo))
            changes = sum(a != c for a, c in zip(combo, problem.candidate_patches, strict=True))
            combos.append((lb, changes, combo))
        combos.sort(key=lambda c: (c[0], c[1]))
        best: AdaptResult | None = None
        solves = 0
        skipped = 0
        last_status = "no assignment"
        timed_out = False
        for lb, _, combo in combos:
            if best is not None and lb >= best.cost - 1e-12:
                break
            if fp.max_time is not None and time.perf_counter() - t0 > fp.max_time:
                timed_out = True
                break
            if self._impossible(problem, combo):
                skipped += 1
                continue
            sub = problem if combo == problem.patches else self.with_patches(problem, combo)
            res = self.solve(sub, inner)
            solves += res.solves
            last_status = res.status
            if res.found and (best is None or res.cost < best.cost - 1e-12):
                best = res
        note = f"{solves} solves, {skipped} assignments impossible"
        if timed_out:
            note += ", time limit"
        if best is None:
            return self._failure(
                problem, f"no assignment found ({note}; last: {last_status})", solves, t0
            )
        return replace(best, status=f"{best.status} ({note})", solves=solves)

    def _solve_bonmin(self, problem: FapaProblem) -> AdaptResult:
        t0 = time.perf_counter()
        n = problem.n
        nlp = self._nlp(n, problem.tail, True)
        n_opt = nlp.n_options
        options = self.options(problem)
        rows = self._n_rows
        opt_a = np.zeros((n - 1, n_opt, rows, 2))
        opt_b = np.ones((n - 1, n_opt, rows))
        opt_z = np.zeros((n - 1, n_opt))
        opt_hat = np.zeros((n - 1, n_opt))
        missing = np.zeros(n - 1)
        b_lo = np.zeros((n - 1, n_opt))
        b_hi = np.zeros((n - 1, n_opt))
        b_0 = np.zeros((n - 1, n_opt))
        for i, opts in enumerate(options):
            for o, kk in enumerate(opts):
                p = self.world.patches[kk]
                opt_a[i, o, : len(p.b)] = p.A
                opt_b[i, o, : len(p.b)] = p.b
                opt_z[i, o] = p.z
                opt_hat[i, o] = float(kk == problem.candidate_patches[i])
                b_hi[i, o] = 1.0
            missing[i] = 0.0 if problem.candidate_patches[i] in opts else 1.0
            cur = problem.current[i + 1]
            here = self.world.patch_at(cur[:2], z=cur[_Z], tol=1e-6)
            k0 = here.index if here is not None and here.index in opts else opts[0]
            b_0[i, opts.index(k0)] = 1.0
        values = dict(problem.values)
        for name in ("patch_a", "patch_b"):
            values.pop(name, None)
        values.update(
            {
                "opt_a": opt_a,
                "opt_b": opt_b,
                "opt_z": opt_z,
                "opt_hat": opt_hat,
                "opt_missing": missing,
            }
        )
        x0 = np.clip(problem.current.T.ravel(), problem.lbx, problem.ubx)
        values["rho"] = np.array([self.params.elastic_weight])
        values["known"] = x0
        pv = nlp.symbols.pack(values)
        free = nlp.free
        lbg, ubg, slack0 = self._feasibility_rows(nlp, x0[free], pv, np.zeros(3))
        solver = self._solver(nlp, "bonmin")
        try:
            with _quiet_stdout():  # bonmin logs its nodes whatever its log levels
                sol = solver(
                    x0=np.concatenate([x0[free], slack0, b_0.ravel()]),
                    p=pv,
                    lbx=np.concatenate([problem.lbx[free], np.zeros(slack0.size), b_lo.ravel()]),
                    ubx=np.concatenate(
                        [problem.ubx[free], np.full(slack0.size, _INF), b_hi.ravel()]
                    ),
                    lbg=lbg,
                    ubg=ubg,
                )
            stats = solver.stats()
        except RuntimeError as exc:
            return self._failure(problem, f"bonmin: error: {exc}", 1, t0)
        status = f"bonmin: {stats.get('return_status', '')}"
        if not stats["success"]:
            return self._failure(problem, status, 1, t0)
        x = np.asarray(sol["x"]).ravel()
        nf = free.size
        full = x0.copy()
        full[free] = x[:nf]
        n_e = slack0.size
        bins = x[nf + n_e :].reshape(n - 1, n_opt)
        chosen = tuple(options[i][int(np.argmax(bins[i, : len(options[i])]))] for i in range(n - 1))
        assigned = self.with_patches(problem, chosen)
        violation = self._violation(x[nf : nf + n_e])
        if violation >= _ESCALATE:
            msg = f"{status}; infeasible: least violation {violation:.2e} m"
            return self._failure(assigned, msg, 1, t0)
        steps = self._subplan(assigned, full)
        why, margins = self.check(assigned, steps)
        if violation > 0.0 or (why and margins is not None):
            # Barely infeasible (a multiplier may exceed ρ), or the smooth form
            # of (21) was optimistic: finish with the F-FAPA solve of that
            # assignment, which retries with a larger ρ and tightens (21).
            res = self.solve(replace(assigned, x0=full), "ipopt")
            return replace(res, status=f"{status}; {res.status}", solves=res.solves + 1)
        if why:
            return self._failure(assigned, f"{status}; rejected: {why}", 1, t0)
        return self._result(assigned, steps, margins, status, 1, t0)
