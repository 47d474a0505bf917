"""The terms and constraints of FAPA's NLP, one function per equation of the paper.

Each constraint function returns :class:`Rows` (expressions with their
bounds); the NLP (:mod:`fapa.adaptation.nlp`) stacks them in the order
(12), (14) or (16)–(17), (21). The NLP is elastic: the rows of (21) per axis
and those of (12)/(14) of each footstep have a nonnegative slack ``e``
(``e[0:3]`` for (21), ``e[3 + i − 1]`` for footstep i) weighted by ρ in the
cost, so that every solve ends at a point instead of a solver failure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from fapa.adaptation.transition import SumWeights, transition
from fapa.robot import GaitBounds

_INF = math.inf


@dataclass
class Rows:
    """Constraint rows lbg ≤ g ≤ ubg."""

    g: list[Any] = field(default_factory=list)
    lbg: list[float] = field(default_factory=list)
    ubg: list[float] = field(default_factory=list)

    def add(self, expr: Any, lo: float, hi: float) -> None:
        self.g.append(expr)
        self.lbg.append(lo)
        self.ubg.append(hi)

    def extend(self, other: Rows) -> None:
        self.g += other.g
        self.lbg += other.lbg
        self.ubg += other.ubg


class ParameterVector:
    """Named flat parameter symbols and their packing into one vector."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.sizes: dict[str, int] = {}
        self.syms: list[Any] = []

    def add(self, name: str, size: int) -> Any:
        s = ca.SX.sym(name, size)
        self.names.append(name)
        self.sizes[name] = size
        self.syms.append(s)
        return s

    def vector(self) -> Any:
        return ca.vertcat(*self.syms)

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        parts = []
        for name in self.names:
            v = np.asarray(values[name], dtype=float).ravel()
            if v.size != self.sizes[name]:
                raise AssertionError(f"parameter {name}: size {v.size} != {self.sizes[name]}")
            parts.append(v)
        return np.concatenate(parts) if parts else np.zeros(0)


@dataclass(frozen=True)
class Footsteps:
    """The subplan's components as symbols: each (n,), footsteps l .. l+F'."""

    x: Any
    y: Any
    z: Any
    theta: Any
    t_ds: Any
    t_ss: Any

    @classmethod
    def of(cls, w: Any, n: int) -> Footsteps:
        """From the decision vector in the order of :data:`fapa.adaptation.problem.FIELDS`."""
        return cls(*(w[c * n : (c + 1) * n] for c in range(6)))


@dataclass(frozen=True)
class Preview:
    """Parameters of (21): the framed state and what the preview holds beyond the subplan.

    Attributes:
        base: (3,) the state's part of (9) per axis (capture point, ZMP, anchor l − 1) [m].
        rot: (cos, sin) of the yaw of footstep l (the frame of (9)).
        u0: t_s^l − t_k [s].
        a_prev: anchor l − 1 (world) [m].
        p_prev: position of footstep l − 1 [m].
        mu: (n,) 0.5 for the plan's last footstep (anchor midway), else 0.
        tail_pos, tail_tds, tail_off, tail_mu: the later footsteps inside the
            preview: positions [m], double supports [s], start offsets after the
            subplan [s], anchor rule.
    """

    base: Any
    rot: Any
    u0: Any
    a_prev: Any
    p_prev: Any
    mu: Any
    tail_pos: Any
    tail_tds: Any
    tail_off: Any
    tail_mu: Any


def deviation_cost(w: Any, cand: Any, weights: np.ndarray, n: int) -> Any:
    """Cost: Σ_c w_c ‖candidate_c − variable_c‖² over x, y, z, θ, T_ds, T_ss of the subplan."""
    cost: Any = 0
    for c in range(6):
        cost += weights[c] * ca.sumsqr(w[c * n : (c + 1) * n] - cand[c * n : (c + 1) * n])
    return cost


def kinematic_region_rows(
    f: Footsteps, kin_n: Any, kin_c: Any, n: int, n_kin: int, slack: Any, b: GaitBounds, dz: bool
) -> Rows:
    """Kinematic region (12) of footstep i in the frame of footstep i − 1, and the yaw bound.

    R(θ_{i−1}) is a variable for i ≥ 2. The height bound is a row only with
    ``dz`` (variable heights, big-M); with fixed patches the heights are known
    and the assignment is refused beforehand (:meth:`Geometry.unreachable`).
    """
    rows = Rows()
    for i in range(1, n):
        dx, dy = f.x[i] - f.x[i - 1], f.y[i] - f.y[i - 1]
        c_, s_ = ca.cos(f.theta[i - 1]), ca.sin(f.theta[i - 1])
        lx, ly = c_ * dx + s_ * dy, -s_ * dx + c_ * dy
        for r in range(n_kin):
            o = ((i - 1) * n_kin + r) * 2
            row = kin_n[o] * lx + kin_n[o + 1] * ly - kin_c[(i - 1) * n_kin + r]
            rows.add(row + slack[3 + i - 1], 0.0, _INF)
        if dz:
            rows.add(f.z[i] - f.z[i - 1], b.dz.low, b.dz.high)
        rows.add(f.theta[i] - f.theta[i - 1], b.dtheta.low, b.dtheta.high)
    return rows


def patch_rows(f: Footsteps, patch_a: Any, patch_b: Any, n: int, n_rows: int, slack: Any) -> Rows:
    """Patch (14): footstep i inside its patch's polygon A p ≤ b (its height is a bound)."""
    rows = Rows()
    for i in range(1, n):
        for r in range(n_rows):
            q = ((i - 1) * n_rows + r) * 2
            row = patch_a[q] * f.x[i] + patch_a[q + 1] * f.y[i] - patch_b[(i - 1) * n_rows + r]
            rows.add(row - slack[3 + i - 1], -_INF, 0.0)
    return rows


@dataclass(frozen=True)
class Options:
    """Parameters of (16)–(17): the patches each footstep may be assigned to.

    Attributes:
        a, b: (F', O, R, 2) and (F', O, R) polygon rows of each option.
        z: (F', O) option heights [m].
        hat: (F', O) 1 for the candidate's patch.
        missing: (F',) 1 when the candidate's patch is not an option.
    """

    a: Any
    b: Any
    z: Any
    hat: Any
    missing: Any


def big_m_rows(
    f: Footsteps, bins: Any, opt: Options, n: int, n_opt: int, n_rows: int, m: float, slack: Any
) -> Rows:
    """Big-M patches (16)–(17): footstep i in option o when its binary is 1; one option each."""
    rows = Rows()
    for i in range(1, n):
        for o in range(n_opt):
            io = (i - 1) * n_opt + o
            relax = m * (1 - bins[io])
            for r in range(n_rows):
                q = (io * n_rows + r) * 2
                row = opt.a[q] * f.x[i] + opt.a[q + 1] * f.y[i] - opt.b[io * n_rows + r]
                rows.add(row - relax - slack[3 + i - 1], -_INF, 0.0)
            rows.add(f.z[i] - opt.z[io] - relax, -_INF, 0.0)
            rows.add(-f.z[i] + opt.z[io] - relax, -_INF, 0.0)
        rows.add(ca.sum1(bins[(i - 1) * n_opt : i * n_opt]), 1.0, 1.0)
    return rows


def patch_change_cost(bins: Any, opt: Options, w_b: float) -> Any:
    """V-FAPA's cost of the assignment: w_b ‖B̂ − B‖² (2 w_b per footstep moved)."""
    return w_b * (ca.sumsqr(opt.hat - bins) + ca.sum1(opt.missing))


def feasibility_terms(f: Footsteps, p: Preview, n: int, tail: int, k: SumWeights) -> list[Any]:
    """Gait feasibility (21): per axis, base − Σ_j (a_j − a_{j−1}) G(t_s^j − t_k, T_ds^j).

    Eq. (9) in the frame of footstep l with the moving-box centres written as
    functions of the subplan's positions and timings (the smooth G of
    :mod:`fapa.adaptation.transition`). Footsteps after l + F that may start
    within the preview keep their positions and durations but start when the
    adapted timings let them; anchors follow the plan's rule.
    """
    cr, sr = p.rot[0], p.rot[1]

    def local(v: Any) -> list[Any]:
        return [cr * v[0] + sr * v[1], -sr * v[0] + cr * v[1], v[2]]

    pos = [ca.vertcat(f.x[i], f.y[i], f.z[i]) for i in range(n)]
    prev_p, prev_a = p.p_prev, p.a_prev
    u = p.u0[0]
    acc: list[Any] = [0, 0, 0]
    for i in range(n):
        a_i = (1 - p.mu[i]) * pos[i] + p.mu[i] * prev_p
        gw = transition(u, f.t_ds[i], k, ca, exact=False)
        dl = local(a_i - prev_a)
        for ax in range(3):
            acc[ax] += dl[ax] * gw
        prev_p, prev_a = pos[i], a_i
        u = u + f.t_ds[i] + f.t_ss[i]
    for j in range(tail):
        p_j = p.tail_pos[3 * j : 3 * j + 3]
        a_j = (1 - p.tail_mu[j]) * p_j + p.tail_mu[j] * prev_p
        gw = transition(u + p.tail_off[j], p.tail_tds[j], k, ca, exact=False)
        dl = local(a_j - prev_a)
        for ax in range(3):
            acc[ax] += dl[ax] * gw
        prev_p, prev_a = p_j, a_j
    return [p.base[ax] - acc[ax] for ax in range(3)]


def feasibility_rows(feas: list[Any], slack: Any) -> Rows:
    """The rows of (21), q + e and q − e per axis; their bounds ±(W d/2 − ε) are set per solve."""
    rows = Rows()
    for ax in range(3):
        rows.add(feas[ax] + slack[ax], -_INF, _INF)
        rows.add(feas[ax] - slack[ax], -_INF, _INF)
    return rows


def elastic_penalty(rho: Any, slack: Any) -> Any:
    """ρ Σ e: the elastic slacks' cost (zero when the constraints hold)."""
    return rho[0] * ca.sum1(slack)
