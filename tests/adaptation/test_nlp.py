"""The NLP's terms: (21) is eq. (9) of the IS-MPC problem, (12)/(14) hold on a nominal plan."""

from __future__ import annotations

import casadi as ca
import numpy as np

from fapa.adaptation import AdaptInput

from .cases import nominal


def _rows_at_current_plan(fapa, problem):
    """(21)'s q per axis and every constraint row of the NLP at the current plan."""
    nlp = fapa.nlps.nlp(problem.n, problem.tail, "fixed")
    full = problem.current.T.ravel()
    values = dict(problem.values, rho=np.array([1.0]), known=full)
    p = nlp.symbols.pack(values)
    q = nlp.gfun.call(full[nlp.free], p)[0]
    gfun = ca.Function("g", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["g"]])
    g = np.asarray(gfun(np.concatenate([full[nlp.free], np.zeros(nlp.n_slacks)]), p)).ravel()
    return nlp, q, g


def test_the_nlps_feasibility_rows_are_eq_9_on_timings_that_are_multiples_of_the_tick(
    scenes, params, solvers
):
    compared = 0
    for scene in ("empty", "two-patches", "stairs"):
        _, plan = scenes[scene]
        fapa = solvers[scene]["f-fapa"]
        traj = nominal(scene, plan, params)
        for k in range(100, len(traj) - 100, 37):
            t, st = traj[k]
            problem = fapa.build(AdaptInput(st, plan, plan, t))
            _, q, _ = _rows_at_current_plan(fapa, problem)
            smooth = fapa.sums.total * 0.5 * np.asarray(params.box) - np.abs(q)
            exact = fapa.checker.mpc_margins(st, plan, t)
            # The smooth form equals the sampled sum when the timings are on the tick.
            assert np.all(np.abs(smooth - exact) < 1e-9), (scene, t, smooth, exact)
            compared += 1
    assert compared >= 30


def test_a_nominal_plan_satisfies_the_nlps_rows_12_and_14_without_slack(scenes, params, solvers):
    for scene in ("two-patches", "stairs"):
        _, plan = scenes[scene]
        fapa = solvers[scene]["f-fapa"]
        t, st = nominal(scene, plan, params)[400]
        problem = fapa.build(AdaptInput(st, plan, plan, t))
        nlp, _, g = _rows_at_current_plan(fapa, problem)
        rows = slice(0, g.size - 6)  # all but (21), whose bounds are set per solve
        assert np.all(g[rows] >= nlp.lbg[rows] - 1e-9)
        assert np.all(g[rows] <= nlp.ubg[rows] + 1e-9)
