"""What every strategy does: never raise on an infeasible push; NLPs built ahead; margins."""

from __future__ import annotations

import math

from fapa.adaptation import AdaptInput, FapaParams, make_fapa
from fapa.mpc import LipState

from .cases import kicked, nominal


def test_a_hopeless_push_is_reported_not_found_and_never_raises(scenes, params, solvers):
    _, plan = scenes["empty"]
    t, st = nominal("empty", plan, params)[450]
    kicked_state = LipState(st.com, st.com_velocity + [3.0, -2.0, 0.0], st.zmp)
    for mode in ("f-fapa", "v-fapa"):
        res = solvers["empty"][mode].adapt(AdaptInput(kicked_state, plan, plan, t))
        assert not res.found and not res.adapted
        assert "infeasible" in res.status
        assert math.isnan(res.cost)
        assert res.subplan == plan.subplan(res.l, len(res.subplan) - 1)


def test_prepare_builds_the_nlps_of_a_plan_ahead_of_time(template, scenes, params):
    world, plan = scenes["empty"]
    fapa = make_fapa(template, world, params, "f-fapa", "sqp", FapaParams(horizon=2))
    assert fapa.prepare(plan) >= 3


def test_a_larger_margin_gives_a_plan_deeper_inside_the_region(scenes, params, solvers):
    import numpy as np

    rng = np.random.default_rng(7)
    fapa = solvers["empty"]["f-fapa"]
    robust = fapa.with_margin(2e-3)
    assert robust.nlps is fapa.nlps and fapa.params.margin == FapaParams().margin
    deeper = 0
    for _ in range(12):
        case = kicked(rng, "empty", scenes, params, vmax=0.25, t_lo=2.0, t_hi=6.0)
        a = fapa.adapt(case.at)
        b = robust.adapt(case.at)
        if a.found and b.found and a.adapted:
            deeper += 1
            assert b.margin >= 2e-3 / 2 - 1e-9
            assert b.cost >= a.cost - 1e-9  # asking more cannot cost less
    assert deeper >= 3


def test_a_solution_costing_the_cutoff_or_more_is_not_checked(scenes, params, solvers, monkeypatch):
    import numpy as np

    from fapa.adaptation.check import Checker
    from fapa.adaptation.strategy import NOT_BETTER

    rng = np.random.default_rng(11)
    fapa = solvers["two-patches"]["f-fapa"]
    checks = []
    check = Checker.check

    def counted(checker, *args, **kwargs):
        checks.append(1)
        return check(checker, *args, **kwargs)

    monkeypatch.setattr(Checker, "check", counted)
    compared = 0
    for _ in range(20):
        case = kicked(rng, "two-patches", scenes, params, vmax=0.25, t_lo=2.0, t_hi=6.0)
        problem = fapa.build(case.at)
        full = fapa.solve(problem)
        if not full.found or full.cost < 1e-6:
            continue
        checks.clear()
        above = fapa.solve(problem, cutoff=full.cost + 1.0)
        assert above.found and above.cost == full.cost and checks
        checks.clear()
        cut = fapa.solve(problem, cutoff=0.999 * full.cost)
        assert not cut.found and NOT_BETTER in cut.status and not checks
        assert cut.x is not None and math.isnan(cut.cost)
        compared += 1
    assert compared >= 5


def test_a_solve_started_where_an_escalated_one_ended_gives_its_answer(template, params):
    import numpy as np
    import pytest
    from helpers import nominal_states

    from .stones import stones

    world, plan = stones(template)
    traj = nominal_states(plan, params)
    fapa = make_fapa(template, world, params, "f-fapa")
    rng = np.random.default_rng(1)
    escalated = 0
    for _ in range(150):
        t, st = traj[int(rng.integers(300, 800))]
        ang, kick = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 0.2)
        dv = kick * np.array([math.cos(ang), math.sin(ang), 0.0])
        pushed = LipState(st.com, st.com_velocity + dv, st.zmp)
        problem = fapa.build(AdaptInput(pushed, plan, plan, t))
        a = fapa.solve(problem)
        if not a.escalated:
            continue
        escalated += 1
        again = fapa.builder.with_patches(problem, problem.patches, a.x)
        b = fapa.solve(again, escalated=True)
        assert b.escalated and b.found == a.found, (a.status, b.status)
        if a.found:
            assert b.cost == pytest.approx(a.cost, rel=1e-4, abs=1e-8)
            assert b.solves < a.solves  # the first, small-weight solve is spared
    assert escalated >= 5
