"""FAPA's NLP: the terms of :mod:`fapa.adaptation.terms` stacked into one CasADi problem.

Built once per subplan size n, number of later footsteps inside the preview
and formulation (:data:`~fapa.adaptation.names.Formulation`: patches fixed
(14); relaxed, (14) on given rows with free heights; variable, big-M
(16)–(17) with binaries), everything that changes from one call to the next a
parameter or a bound.
The decision vector is [v, e(, B)]: the components of the subplan that can
change, the elastic slacks, the binaries of the big-M formulation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from fapa.adaptation.buffered import Buffered
from fapa.adaptation.geometry import Geometry
from fapa.adaptation.names import Formulation
from fapa.adaptation.problem import TH, FapaParams, X, Y, Z
from fapa.adaptation.terms import (
    Footsteps,
    Options,
    ParameterVector,
    Preview,
    Rows,
    big_m_rows,
    deviation_cost,
    elastic_penalty,
    feasibility_rows,
    feasibility_terms,
    kinematic_region_rows,
    patch_change_cost,
    patch_rows,
)
from fapa.adaptation.transition import SumWeights
from fapa.robot import GaitBounds


@dataclass
class Nlp:
    """A built NLP: the CasADi problem, its constant constraint bounds, its solvers.

    Attributes:
        n: subplan size.
        tail: later footsteps inside the preview.
        form: the formulation (``"minlp"``: binaries after the slacks).
        symbols: the parameter vector.
        lbg, ubg: constraint bounds; those of (21), the last six rows, are set per solve.
        problem: the CasADi ``{"x", "p", "f", "g"}``.
        n_options: patch choices per footstep (1 with fixed patches).
        gfun: (v, p) → the three (21) expressions q per axis.
        free: entries of the full decision vector that are NLP variables.
        solvers: CasADi solvers by name, made on first use.
    """

    n: int
    tail: int
    form: Formulation
    symbols: ParameterVector
    lbg: np.ndarray
    ubg: np.ndarray
    problem: dict[str, Any]
    n_options: int
    gfun: Buffered
    free: np.ndarray
    solvers: dict[str, Any] = field(default_factory=dict)

    @property
    def minlp(self) -> bool:
        """The big-M formulation (binaries after the slacks)."""
        return self.form == "minlp"

    @property
    def n_slacks(self) -> int:
        """Elastic slacks: three of (21), one of (12)/(14) per adapted footstep."""
        return 3 + self.n - 1

    @property
    def discrete(self) -> list[bool]:
        """Which entries of the decision vector are binaries."""
        n_bin = (self.n - 1) * self.n_options if self.minlp else 0
        return [False] * (self.free.size + self.n_slacks) + [True] * n_bin


def free_entries(n: int, free_heights: bool) -> np.ndarray:
    """Entries of the full (6n,) vector that are NLP variables.

    The pose of footstep l (18) and, with fixed patches, the heights (14) are
    parameters; the other fixed components are variables with equal bounds.
    """
    fixed = {c * n for c in (X, Y, Z, TH)}
    if not free_heights:
        fixed |= {Z * n + i for i in range(1, n)}
    return np.array([k for k in range(6 * n) if k not in fixed], dtype=int)


def _declare_preview(sym: ParameterVector, n: int, tail: int) -> Preview:
    return Preview(
        base=sym.add("base", 3),
        rot=sym.add("rot", 2),
        u0=sym.add("u0", 1),
        a_prev=sym.add("a_prev", 3),
        p_prev=sym.add("p_prev", 3),
        mu=sym.add("mu", n),
        tail_pos=sym.add("tail_pos", 3 * tail),
        tail_tds=sym.add("tail_tds", tail),
        tail_off=sym.add("tail_off", tail),
        tail_mu=sym.add("tail_mu", tail),
    )


def _declare_options(sym: ParameterVector, n: int, n_opt: int, rows: int) -> Options:
    return Options(
        a=sym.add("opt_a", (n - 1) * n_opt * rows * 2),
        b=sym.add("opt_b", (n - 1) * n_opt * rows),
        z=sym.add("opt_z", (n - 1) * n_opt),
        hat=sym.add("opt_hat", (n - 1) * n_opt),
        missing=sym.add("opt_missing", n - 1),
    )


def build_nlp(
    n: int,
    tail: int,
    form: Formulation,
    geometry: Geometry,
    bounds: GaitBounds,
    sums: SumWeights,
    params: FapaParams,
) -> Nlp:
    """The NLP of a subplan of size n with ``tail`` later footsteps in the preview.

    Minimizes the deviation cost (+ the patch change cost of the big-M
    formulation) + ρ Σ e subject to (12), (14) or (16)–(17), and (21).
    """
    minlp, free_heights = form == "minlp", form != "fixed"
    sym = ParameterVector()
    free = free_entries(n, free_heights)
    v = ca.SX.sym("v", free.size)
    known = sym.add("known", 6 * n)
    slot = {int(k): j for j, k in enumerate(free)}
    w = ca.vertcat(*(v[slot[k]] if k in slot else known[k] for k in range(6 * n)))
    f = Footsteps.of(w, n)
    preview = _declare_preview(sym, n, tail)
    cand = sym.add("cand", 6 * n)
    rho = sym.add("rho", 1)
    nk, n_rows = geometry.n_kin, geometry.n_rows
    kin_n = sym.add("kin_n", (n - 1) * nk * 2)
    kin_c = sym.add("kin_c", (n - 1) * nk)
    n_opt = geometry.n_options if minlp else 1
    if minlp:
        opt = _declare_options(sym, n, n_opt, n_rows)
        bins = ca.SX.sym("b", (n - 1) * n_opt)
    else:
        patch_a = sym.add("patch_a", (n - 1) * n_rows * 2)
        patch_b = sym.add("patch_b", (n - 1) * n_rows)

    cost = deviation_cost(w, cand, params.weights, n)
    slack = ca.SX.sym("e", 3 + n - 1)
    rows = Rows()
    rows.extend(kinematic_region_rows(f, kin_n, kin_c, n, nk, slack, bounds, dz=free_heights))
    if minlp:
        rows.extend(big_m_rows(f, bins, opt, n, n_opt, n_rows, params.big_m, slack))
        cost += patch_change_cost(bins, opt, params.w_b)
    else:
        rows.extend(patch_rows(f, patch_a, patch_b, n, n_rows, slack))
    feas = feasibility_terms(f, preview, n, tail, sums)
    rows.extend(feasibility_rows(feas, slack))
    cost += elastic_penalty(rho, slack)

    p = sym.vector()
    x = ca.vertcat(v, slack, bins) if minlp else ca.vertcat(v, slack)
    return Nlp(
        n=n,
        tail=tail,
        form=form,
        symbols=sym,
        lbg=np.array(rows.lbg),
        ubg=np.array(rows.ubg),
        problem={"x": x, "p": p, "f": cost, "g": ca.vertcat(*rows.g)},
        n_options=n_opt,
        gfun=Buffered(ca.Function("feas", [v, p], [ca.vertcat(*feas)])),
        free=free,
    )


def feasibility_bounds(
    nlp: Nlp, guess: np.ndarray, p: np.ndarray, bound: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constraint bounds with (21) at ±``bound`` [m], and slacks that make ``guess`` feasible.

    Args:
        nlp: the NLP.
        guess: its variables v.
        p: its parameter vector.
        bound: (3,) W d/2 − ε (− any tightening) per axis [m].
    """
    q = nlp.gfun.call(guess, p)[0]
    lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
    lbg[-6::2] = -bound  # rows q + e ≥ −bound
    ubg[-5::2] = bound  # rows q − e ≤ bound
    slack0 = np.zeros(nlp.n_slacks)
    slack0[:3] = np.maximum(np.abs(q) - bound, 0.0)
    return lbg, ubg, slack0
