"""The CasADi solvers of FAPA's NLPs (sqpmethod, ipopt, bonmin), and the cache of both.

Construction only: the solves are in :mod:`fapa.adaptation.solve` and the
strategies. Every NLP and solver is made on first use and kept (tens of
milliseconds each); :meth:`fapa.adaptation.Fapa.prepare` makes them ahead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca

from fapa.adaptation.buffered import Buffered
from fapa.adaptation.geometry import Geometry
from fapa.adaptation.names import Formulation, NlpSolver
from fapa.adaptation.nlp import Nlp, build_nlp
from fapa.adaptation.problem import FapaParams
from fapa.adaptation.transition import SumWeights
from fapa.robot import GaitBounds

log = logging.getLogger(__name__)

IPOPT_EXTRA: dict[str, Any] = {"ipopt.mu_init": 1e-3}
"""The start (the current plan) is close to the solution: a small barrier parameter."""

SQP_HESSIAN: dict[str, Any] = {"hessian_approximation": "limited-memory", "lbfgs_memory": 3}
"""Hessian of the SQP. The exact Lagrangian Hessian is strongly indefinite (the
bilinear footstep × timing terms of (21) times multipliers up to ρ) and its
convexifications let the QP subproblems fail; a Gauss-Newton Hessian (the
cost's) converges slowly when a multiplier is large; L-BFGS does best, and
keeps the QPs strictly convex for DAQP's dual active-set method."""

_QUIET: dict[str, Any] = {"print_time": False, "show_eval_warnings": False, "error_on_fail": False}


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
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


def make_ipopt(nlp: Nlp, params: FapaParams) -> Any:
    """ipopt, tolerances 1e-8, the wall-time limit ``params.max_time``."""
    opts: dict[str, Any] = {
        **_QUIET,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": params.max_iter,
        "ipopt.tol": 1e-8,
        "ipopt.constr_viol_tol": 1e-8,
    }
    opts.update(IPOPT_EXTRA)
    if params.max_time is not None:
        opts["ipopt.max_wall_time"] = float(params.max_time)
    return ca.nlpsol("ffapa_ipopt", "ipopt", nlp.problem, opts)


def make_sqp(nlp: Nlp, params: FapaParams) -> Any:
    """CasADi ``sqpmethod`` with DAQP and the Hessian of :data:`SQP_HESSIAN`."""
    opts: dict[str, Any] = {
        **_QUIET,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": params.max_iter,
        "max_iter_ls": 3,
        "tol_pr": 1e-8,
        "tol_du": 1e-6,
        "qpsol": "daqp",
        "qpsol_options": {"error_on_fail": False},
    }
    opts.update(SQP_HESSIAN)
    if opts.get("hess_lag") == "gauss-newton":
        x, p = nlp.problem["x"], nlp.problem["p"]
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", nlp.problem["g"].shape[0])
        hess = ca.triu(ca.hessian(nlp.problem["f"], x)[0] * lam_f)
        opts["hess_lag"] = ca.Function(
            "ffapa_hess", [x, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"]
        )
    return ca.nlpsol("ffapa_sqp", "sqpmethod", nlp.problem, opts)


def make_bonmin(nlp: Nlp, params: FapaParams) -> Any:
    """bonmin on the big-M MINLP, silent, the time limit ``params.max_time``."""
    opts: dict[str, Any] = {
        **_QUIET,
        "discrete": nlp.discrete,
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
    if params.max_time is not None:
        opts["bonmin.time_limit"] = float(params.max_time)
    return ca.nlpsol("vfapa_bonmin", "bonmin", nlp.problem, opts)


MAKERS: dict[NlpSolver, Callable[[Nlp, FapaParams], Any]] = {
    "sqp": make_sqp,
    "ipopt": make_ipopt,
    "bonmin": make_bonmin,
}


class NlpLibrary:
    """The NLPs of one robot, world and IS-MPC parametrization, and their solvers.

    The weights, big-M, iteration and time limits of ``params`` are those the
    NLPs and solvers are built with.
    """

    def __init__(
        self, geometry: Geometry, bounds: GaitBounds, sums: SumWeights, params: FapaParams
    ) -> None:
        self.geometry = geometry
        self.bounds = bounds
        self.sums = sums
        self.params = params
        self._nlps: dict[tuple[int, int, Formulation], Nlp] = {}

    def nlp(self, n: int, tail: int, form: Formulation) -> Nlp:
        """The NLP of a subplan size, tail and formulation, built on first use."""
        key = (n, tail, form)
        if key not in self._nlps:
            t0 = time.perf_counter()
            self._nlps[key] = build_nlp(
                n, tail, form, self.geometry, self.bounds, self.sums, self.params
            )
            log.debug("built FAPA NLP %s in %.1f ms", key, 1e3 * (time.perf_counter() - t0))
        return self._nlps[key]

    def solver(self, nlp: Nlp, name: NlpSolver) -> Buffered:
        """The CasADi solver ``name`` of a built NLP, made on first use (called through its
        buffer, :mod:`fapa.adaptation.buffered`)."""
        if name not in nlp.solvers:
            t0 = time.perf_counter()
            nlp.solvers[name] = Buffered(MAKERS[name](nlp, self.params))
            ms = 1e3 * (time.perf_counter() - t0)
            log.debug("created %s for FAPA NLP (%d, %d) in %.1f ms", name, nlp.n, nlp.tail, ms)
        return nlp.solvers[name]
