"""One solve of FAPA's elastic NLP, and what a solution's slacks and values mean.

A solution is accepted only with the slacks of (12)/(14) at zero and those of
(21) within min(ε/2, 1 µm): the plan is then still at least ε/2 inside the
region. A small violation is retried with a larger elastic weight first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fapa.adaptation.names import Formulation, NlpSolver
from fapa.adaptation.nlp import feasibility_bounds
from fapa.adaptation.problem import DS, SS, TH, FapaProblem, X, Y, Z
from fapa.adaptation.solvers import NlpLibrary
from fapa.plan import Footstep

SAME_TOL = 1e-7
"""A component that moved less than this counts as unchanged [m, rad, s]."""
GEO_TOL = 1e-7
"""Largest slack of (12)/(14) accepted from a solver [m]."""
FEAS_TOL = 1e-6
"""Largest slack of (21) accepted from a solver [m] (at most ε/2)."""
ESCALATE = 2e-3
"""A least violation below this [m] is retried with a larger elastic weight..."""
ESCALATE_FACTOR = 100.0
"""... this many times larger."""
RETIGHTEN = 3
"""Solves with (21) tightened by the exact check's deficit before giving up..."""
RETIGHTEN_EXTRA = 5e-6
"""... plus this much [m]."""


@dataclass(frozen=True, eq=False)
class NlpRun:
    """One NLP solve.

    Attributes:
        x: the full (6n,) decision vector (the guess on a solver error).
        slack: the elastic slacks [m] (∞ on a solver error).
        status: the solver's return status.
        success: the solver converged.
    """

    x: np.ndarray
    slack: np.ndarray
    status: str
    success: bool


def run_nlp(
    nlps: NlpLibrary,
    problem: FapaProblem,
    name: NlpSolver,
    rho: float,
    bound: np.ndarray,
    x0: np.ndarray | None = None,
    form: Formulation = "fixed",
) -> NlpRun:
    """Solve the NLP of ``problem`` once; never raises on solver failure.

    Args:
        nlps: the NLPs and solvers.
        problem: the problem.
        name: ``"sqp"`` or ``"ipopt"``.
        rho: weight of the elastic slacks [1/m].
        bound: (3,) the bound of (21) per axis [m] (W d/2 − ε − any tightening).
        x0: initial guess (default: the problem's).
        form: ``"fixed"`` (the F-FAPA NLP) or ``"relaxed"`` (its patch rows and
            height bounds those of a relaxation of the patch choice).
    """
    nlp = nlps.nlp(problem.n, problem.tail, form)
    solver = nlps.solver(nlp, name)
    guess = problem.x0 if x0 is None else x0
    values = dict(problem.values)
    values["rho"] = np.array([rho])
    values["known"] = guess
    p = nlp.symbols.pack(values)
    free = nlp.free
    lbg, ubg, slack0 = feasibility_bounds(nlp, guess[free], p, bound)
    n_e = slack0.size
    try:
        sol = solver(
            x0=np.concatenate([guess[free], slack0]),
            p=p,
            lbx=np.concatenate([problem.lbx[free], np.zeros(n_e)]),
            ubx=np.concatenate([problem.ubx[free], np.full(n_e, math.inf)]),
            lbg=lbg,
            ubg=ubg,
        )
    except RuntimeError as exc:  # a solver-internal error
        return NlpRun(guess, np.full(n_e, math.inf), f"error: {exc}", False)
    try:
        stats = solver.stats()
    except RuntimeError:  # no status recorded (e.g. a failed QP subproblem)
        return NlpRun(guess, np.full(n_e, math.inf), "solver failure", False)
    x = np.asarray(sol["x"]).ravel()
    full = guess.copy()
    full[free] = x[: free.size]
    status = str(stats.get("return_status", ""))
    # A vanishing SQP step means the QP model is stationary: converged.
    success = bool(stats.get("success", False)) or status == "Search_Direction_Becomes_Too_Small"
    return NlpRun(full, x[free.size : free.size + n_e], status, success)


def violation(slack: np.ndarray, margin: float) -> float:
    """The largest elastic slack [m] if it exceeds its tolerance, else 0.

    The slacks of (21) may reach min(ε/2, 1 µm) (``margin``: ε [m]); those of
    (12)/(14) the solver's tolerance.
    """
    feas = float(np.max(slack[:3]))
    geo = float(np.max(slack[3:], initial=0.0))
    if feas > min(0.5 * margin, FEAS_TOL) or geo > GEO_TOL:
        return max(feas, geo)
    return 0.0


def values_of(problem: FapaProblem, x: np.ndarray) -> np.ndarray:
    """(n, 6) values of footsteps l .. l+F' of a decision vector (fixed entries exactly
    their values), in the order of :data:`fapa.adaptation.problem.FIELDS`."""
    n = problem.n
    x = x[: 6 * n].copy()
    same = problem.lbx == problem.ubx
    x[same] = problem.lbx[same]
    return x.reshape(6, n).T


def subplan_of(problem: FapaProblem, x: np.ndarray) -> tuple[Footstep, ...]:
    """The footsteps l .. l+F' of a decision vector (fixed entries exactly their values)."""
    n = problem.n
    vals = values_of(problem, x)
    sides = [f.side for f in problem.current_subplan]
    return tuple(
        Footstep(
            float(vals[i, X]),
            float(vals[i, Y]),
            float(vals[i, Z]),
            float(vals[i, TH]),
            float(vals[i, DS]),
            float(vals[i, SS]),
            sides[i],
        )
        for i in range(n)
    )
