"""V-FAPA by bonmin: the paper's MINLP, patches by big-M (16)–(17) with binaries.

A bonmin solution that is barely infeasible (a multiplier may exceed ρ) or that
the exact check of (9) rejects (the smooth form of (21) was optimistic) is
finished by the F-FAPA solve of its assignment with ipopt, which retries with
a larger ρ and tightens (21).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from fapa.adaptation import solve as nlp_solve
from fapa.adaptation.names import Formulation, NlpSolver
from fapa.adaptation.nlp import Nlp, feasibility_bounds
from fapa.adaptation.problem import AdaptResult, FapaProblem, Z
from fapa.adaptation.solvers import quiet_stdout
from fapa.adaptation.strategy import BUDGET_SPENT
from fapa.adaptation.vfapa import VFapa


@dataclass(frozen=True, eq=False)
class _Binaries:
    """The option parameters of (16)–(17) and the binaries' bounds and guess, (F', O) each."""

    values: dict[str, np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    guess: np.ndarray


class VFapaBonmin(VFapa):
    """V-FAPA as one MINLP solved by bonmin."""

    free_heights: ClassVar[bool] = True

    @property
    def nlp_solvers(self) -> tuple[tuple[Formulation, NlpSolver], ...]:
        return (("minlp", "bonmin"), *super().nlp_solvers)

    def _binaries(self, problem: FapaProblem, options: list[list[int]], n_opt: int) -> _Binaries:
        """Options of each footstep; the guess: the patch the current footstep is on."""
        n, rows = problem.n, self.geometry.n_rows
        opt_a = np.zeros((n - 1, n_opt, rows, 2))
        opt_b = np.ones((n - 1, n_opt, rows))
        opt_z = np.zeros((n - 1, n_opt))
        opt_hat = np.zeros((n - 1, n_opt))
        missing = np.zeros(n - 1)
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
            here = self.world.patch_at(cur[:2], z=cur[Z], tol=1e-6)
            k0 = here.index if here is not None and here.index in opts else opts[0]
            b_0[i, opts.index(k0)] = 1.0
        values = {
            "opt_a": opt_a,
            "opt_b": opt_b,
            "opt_z": opt_z,
            "opt_hat": opt_hat,
            "opt_missing": missing,
        }
        return _Binaries(values, np.zeros((n - 1, n_opt)), b_hi, b_0)

    def _minlp(
        self, problem: FapaProblem, nlp: Nlp, binaries: _Binaries, x0: np.ndarray
    ) -> tuple[np.ndarray, str, bool]:
        """One bonmin solve: (its decision vector, status, success); raises RuntimeError."""
        values = {k: v for k, v in problem.values.items() if k not in ("patch_a", "patch_b")}
        values.update(binaries.values)
        values["rho"] = np.array([self.params.elastic_weight])
        values["known"] = x0
        pv = nlp.symbols.pack(values)
        free = nlp.free
        lbg, ubg, slack0 = feasibility_bounds(nlp, x0[free], pv, self._bound(np.zeros(3)))
        solver = self.nlps.solver(nlp, "bonmin")
        with quiet_stdout():  # bonmin logs its nodes whatever its log levels
            sol = solver(
                x0=np.concatenate([x0[free], slack0, binaries.guess.ravel()]),
                p=pv,
                lbx=np.concatenate([problem.lbx[free], np.zeros(slack0.size), binaries.lo.ravel()]),
                ubx=np.concatenate(
                    [problem.ubx[free], np.full(slack0.size, math.inf), binaries.hi.ravel()]
                ),
                lbg=lbg,
                ubg=ubg,
            )
        stats = solver.stats()
        status = f"bonmin: {stats.get('return_status', '')}"
        return np.asarray(sol["x"]).ravel(), status, bool(stats.get("success", False))

    def _adapt(
        self,
        problem: FapaProblem,
        t0: float,
        deadline: float,
        soft_deadline: float | None = None,
    ) -> AdaptResult:
        # One MINLP solve: the soft deadline has nothing to end early.
        if time.perf_counter() >= deadline:
            failure = AdaptResult.failure(problem, f"bonmin: {BUDGET_SPENT}", 0, t0)
            return replace(failure, complete=False)
        n = problem.n
        nlp = self.nlps.nlp(n, problem.tail, "minlp")
        options = self.options(problem)
        x0 = np.clip(problem.current.T.ravel(), problem.lbx, problem.ubx)
        try:
            x, status, success = self._minlp(
                problem, nlp, self._binaries(problem, options, nlp.n_options), x0
            )
        except RuntimeError as exc:
            return AdaptResult.failure(problem, f"bonmin: error: {exc}", 1, t0)
        if not success:
            return AdaptResult.failure(problem, status, 1, t0)
        nf, n_e = nlp.free.size, nlp.n_slacks
        full = x0.copy()
        full[nlp.free] = x[:nf]
        bins = x[nf + n_e :].reshape(n - 1, nlp.n_options)
        chosen = tuple(options[i][int(np.argmax(bins[i, : len(options[i])]))] for i in range(n - 1))
        assigned = self.with_patches(problem, chosen)
        violation = nlp_solve.violation(x[nf : nf + n_e], self.params.margin)
        if violation >= nlp_solve.ESCALATE:
            msg = f"{status}; infeasible: least violation {violation:.2e} m"
            return AdaptResult.failure(assigned, msg, 1, t0)
        steps = nlp_solve.subplan_of(assigned, full)
        why, margins = self.check(assigned, steps)
        if violation > 0.0 or (why and margins is not None):
            # Barely infeasible, or the smooth form of (21) was optimistic:
            # finish with the F-FAPA solve of that assignment.
            res = self.solve(replace(assigned, x0=full), deadline)
            return replace(res, status=f"{status}; {res.status}", solves=res.solves + 1)
        if why:
            return AdaptResult.failure(assigned, f"{status}; rejected: {why}", 1, t0)
        return self.verified(assigned, steps, margins, status, 1, t0)
