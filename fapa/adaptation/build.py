"""One adaptation's problem data at t_k: bounds (13), (18)–(20), patches (14), parameters.

Everything that changes from one call to the next is a variable bound or a
parameter value of the NLP (:mod:`fapa.adaptation.nlp`), built once per
subplan size and number of later footsteps inside the preview.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from fapa.adaptation.geometry import Geometry
from fapa.adaptation.problem import (
    DS,
    SS,
    TH,
    AdaptInput,
    FapaParams,
    FapaProblem,
    X,
    Y,
    Z,
    footstep_values,
)
from fapa.adaptation.transition import SumWeights
from fapa.errors import InputError, PlanError
from fapa.mpc import LipState, MpcParams, frame_state
from fapa.plan import Plan
from fapa.robot import GaitBounds

_INF = math.inf


def check_plans(plan: Plan, candidate: Plan) -> None:
    """Refuse a candidate plan whose footsteps do not match the current plan's.

    Raises:
        PlanError: different footstep counts or sides.
    """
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


def timing_bounds(lb: np.ndarray, ub: np.ndarray, b: GaitBounds) -> None:
    """Timings (13): T_ds and T_ss of every footstep within the robot's bounds."""
    lb[:, DS], ub[:, DS] = b.t_ds.low, b.t_ds.high
    lb[:, SS], ub[:, SS] = b.t_ss.low, b.t_ss.high


def current_footstep_bounds(
    lb: np.ndarray,
    ub: np.ndarray,
    cur: np.ndarray,
    in_ss: bool,
    tau: float,
    remaining: float,
    last: bool,
    b: GaitBounds,
    dt: float,
    t_change: float,
) -> list[bool]:
    """Current footstep (18)–(20) as variable bounds; which footsteps (20) fixes.

    Footstep l keeps its pose (18); in its single support T_ds^l is fixed (19);
    closer than ``t_change`` to the end of step l, footstep l + 1 is fixed (20).
    The current phase cannot end in the past: T_ds^l ≥ τ + δ in double support,
    T_ds^l + T_ss^l ≥ τ + δ in single support (τ = t_k − t_s^l). The final
    standing phase of the plan's last footstep (``last``) keeps its duration.
    """
    n = cur.shape[0]

    def fix(i: int, c: int) -> None:
        lb[i, c] = ub[i, c] = cur[i, c]

    for c in (X, Y, Z, TH):  # (18)
        fix(0, c)
    if in_ss:  # (19)
        fix(0, DS)
        lo = max(b.t_ss.low, tau + dt - cur[0, DS])
        if lo > b.t_ss.high:
            fix(0, SS)
        else:
            lb[0, SS] = lo
    else:
        lo = max(b.t_ds.low, tau + dt)
        if lo > b.t_ds.high:
            fix(0, DS)
        else:
            lb[0, DS] = lo
    if last:
        fix(n - 1, SS)
    fixed = [False] * (n - 1)
    if n > 1 and remaining < t_change:  # (20)
        fixed[0] = True
        for c in range(6):
            fix(1, c)
    return fixed


def preview_tail(plan: Plan, first: int, earliest: float, horizon: float) -> int:
    """Footsteps from ``first`` on that can start within the preview ``horizon`` [s].

    ``earliest``: the earliest start of footstep ``first`` relative to t_k [s].
    """
    tail, u, j = 0, earliest, first
    while j < len(plan.steps) and u < horizon + 1e-9:
        tail, u, j = tail + 1, u + plan.steps[j].duration, j + 1
    return tail


def nlp_sizes(plan: Plan, b: GaitBounds, mp: MpcParams, horizon: int) -> set[tuple[int, int]]:
    """Every (subplan size, tail) an adaptation along ``plan`` can need."""
    n_steps = len(plan.steps)
    shortest = b.t_ds.low + b.t_ss.low
    keys: set[tuple[int, int]] = set()
    for l in range(1, n_steps):
        n = min(horizon, n_steps - 1 - l) + 1
        # The next footstep's earliest start: t_k at t_s^l.
        tail = preview_tail(plan, l + n, (n - 1) * shortest, mp.P * mp.dt)
        keys.update((n, k) for k in range(tail + 1))
    return keys


class ProblemBuilder:
    """Builds the :class:`FapaProblem` of an adaptation (no solve).

    The last problem built is kept: the searches of one FAPA run (the robust
    one, then the ε-margin one, strategies that share this builder) build
    the same problem from the same input, whose margin enters only the
    solves. Problems are immutable: every change is a copy.
    """

    def __init__(self, geometry: Geometry, mpc_params: MpcParams) -> None:
        self.geometry = geometry
        self.world = geometry.world
        self.bounds = geometry.robot.bounds
        self.mpc_params = mpc_params
        self.sums = SumWeights.of(mpc_params)
        self._last: tuple[AdaptInput, tuple[object, ...], FapaProblem] | None = None

    def build(
        self,
        at: AdaptInput,
        params: FapaParams,
        free_heights: bool,
        patches: Sequence[int] | None = None,
    ) -> FapaProblem:
        """The problem of an adaptation; ``free_heights``: (14)'s heights left to big-M (17)."""
        key = (
            params.horizon,
            params.t_change,
            free_heights,
            None if patches is None else tuple(patches),
        )
        if self._last is not None and self._last[0] is at and self._last[1] == key:
            return self._last[2]
        problem = self._build(at, params, free_heights, patches)
        self._last = (at, key, problem)
        return problem

    def _build(
        self,
        at: AdaptInput,
        params: FapaParams,
        free_heights: bool,
        patches: Sequence[int] | None,
    ) -> FapaProblem:
        state, plan, candidate, t = at.state, at.plan, at.candidate, at.t
        check_plans(plan, candidate)
        mp, b, geo = self.mpc_params, self.bounds, self.geometry
        n_steps = len(plan.steps)
        phase = plan.phase_at(t)
        l = phase.step
        n = min(params.horizon, n_steps - 1 - l) + 1
        sub = plan.steps[l : l + n]
        cur = footstep_values(sub)
        cand = footstep_values(candidate.steps[l : l + n])
        t_s = float(plan.start_times[l])
        tau = t - t_s
        lb = np.full((n, 6), -_INF)
        ub = np.full((n, 6), _INF)
        lb[:, X], ub[:, X] = geo.xy_lo[0], geo.xy_hi[0]
        lb[:, Y], ub[:, Y] = geo.xy_lo[1], geo.xy_hi[1]
        timing_bounds(lb, ub, b)
        in_ss = not phase.in_double_support
        remaining = t_s + sub[0].duration - t
        last = l + n - 1 == n_steps - 1
        fixed = current_footstep_bounds(
            lb, ub, cur, in_ss, tau, remaining, last, b, mp.dt, params.t_change
        )
        cand_patches = tuple(geo.patch_of(f) for f in candidate.steps[l + 1 : l + n])
        if patches is None:  # a footstep fixed by (20) keeps its own
            chosen = tuple(
                geo.patch_of(sub[i + 1]) if fixed[i] else cand_patches[i] for i in range(n - 1)
            )
        else:
            chosen = self._assignment(patches, l, n)
        self._height_bounds(lb, ub, chosen, fixed, free_heights)
        # Later footsteps that can start within the preview: shortest timings.
        earliest = -tau + float(np.sum(lb[:, DS] + lb[:, SS]))
        tail = preview_tail(plan, l + n, earliest, mp.P * mp.dt)
        values = self._values(state, plan, l, n, tail, tau, cand)
        values.update(self._patch_values(chosen, n))
        lbx, ubx = lb.T.ravel(), ub.T.ravel()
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
            x0=np.clip(cur.T.ravel(), lbx, ubx),
            values=values,
            patches=chosen,
            candidate_patches=cand_patches,
            fixed=tuple(fixed),
            in_double_support=not in_ss,
        )
        return self.project_guess(problem)

    @staticmethod
    def _assignment(patches: Sequence[int], l: int, n: int) -> tuple[int, ...]:
        chosen = tuple(int(k) for k in patches)
        if len(chosen) != n - 1:
            raise InputError(
                f"expected {n - 1} patches (footsteps {l + 1}..{l + n - 1}), got {len(chosen)}"
            )
        return chosen

    def _height_bounds(
        self,
        lb: np.ndarray,
        ub: np.ndarray,
        chosen: Sequence[int],
        fixed: Sequence[bool],
        free_heights: bool,
    ) -> None:
        """Patch (14): each free footstep at its patch's height, or within the world's for (17)."""
        geo = self.geometry
        for i in range(len(chosen)):
            if not fixed[i]:
                if free_heights:
                    lb[i + 1, Z], ub[i + 1, Z] = geo.z_lo, geo.z_hi
                else:
                    lb[i + 1, Z] = ub[i + 1, Z] = self.world.patches[chosen[i]].z

    def _values(
        self, state: LipState, plan: Plan, l: int, n: int, tail: int, tau: float, cand: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Parameter values of the NLP's terms (:mod:`fapa.adaptation.terms`)."""
        mp, geo, total = self.mpc_params, self.geometry, self.sums.total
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
        base = cu - (1.0 - total) * xz - total * a_loc
        later = plan.steps[l + n : l + n + tail]
        durations = np.array([f.duration for f in later])
        kin_n = np.zeros((max(n - 1, 0), geo.n_kin, 2))
        kin_c = np.zeros((max(n - 1, 0), geo.n_kin))
        for i in range(1, n):
            kin_n[i - 1], kin_c[i - 1] = geo.kin[plan.steps[l + i].side]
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
        rows = self.geometry.n_rows
        a = np.zeros((max(n - 1, 0), rows, 2))
        bb = np.ones((max(n - 1, 0), rows))
        for i, kk in enumerate(chosen):
            p = self.world.patches[kk]
            a[i, : len(p.b)] = p.A
            bb[i, : len(p.b)] = p.b
        return {"patch_a": a, "patch_b": bb}

    def project_guess(self, problem: FapaProblem) -> FapaProblem:
        """Initial guess: the current plan, each free footstep moved into its patch."""
        x0 = self._projected(problem.x0, problem.n, problem.patches, problem.fixed)
        return replace(problem, x0=np.clip(x0, problem.lbx, problem.ubx))

    def _projected(
        self, x0: np.ndarray, n: int, patches: Sequence[int], fixed: Sequence[bool]
    ) -> np.ndarray:
        """A copy of x0 with each free footstep moved a little inside its patch when outside."""
        x0 = x0.copy()
        polygons = self.geometry.polygons
        for i, kk in enumerate(patches):
            if fixed[i]:
                continue
            xy = np.array([x0[i + 1], x0[n + i + 1]])
            q, _ = polygons[kk].nearest(xy)
            if q is not xy:  # moved: a little inside, strictly feasible for (14)
                gap = polygons[kk].centroid - q
                q = q + 1e-4 * gap / max(float(np.linalg.norm(gap)), 1e-9)
                x0[i + 1], x0[n + i + 1] = q
        return x0

    def with_patches(
        self, problem: FapaProblem, patches: Sequence[int], guess: np.ndarray | None = None
    ) -> FapaProblem:
        """The same adaptation with footsteps l+1 .. l+F' assigned to other patches.

        ``guess``: where the initial guess starts before it is moved into the
        patches (default: the current plan).
        """
        chosen = tuple(int(k) for k in patches)
        lbx, ubx = problem.lbx.copy(), problem.ubx.copy()
        n = problem.n
        for i, kk in enumerate(chosen):
            if not problem.fixed[i]:
                lbx[Z * n + i + 1] = ubx[Z * n + i + 1] = self.world.patches[kk].z
        values = dict(problem.values)
        values.update(self._patch_values(chosen, n))
        start = problem.current.T.ravel() if guess is None else guess
        x0 = self._projected(np.clip(start, lbx, ubx), n, chosen, problem.fixed)
        x0 = np.clip(x0, lbx, ubx)
        return replace(problem, lbx=lbx, ubx=ubx, x0=x0, values=values, patches=chosen)
