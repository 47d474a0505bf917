"""The problem data of an adaptation: plans checked, bounds (18)–(20), patches."""

from __future__ import annotations

import pytest

from fapa.adaptation import AdaptInput
from fapa.adaptation.problem import DS, SS, X, Z
from fapa.errors import InputError, PlanError
from fapa.plan import Plan

from .cases import nominal


def test_plans_that_do_not_match_the_candidate_are_refused(scenes, params, solvers):
    _, plan = scenes["empty"]
    t, st = nominal("empty", plan, params)[300]
    shorter = Plan(plan.steps[:-1], plan.t_init)
    with pytest.raises(PlanError, match="footsteps"):
        solvers["empty"]["f-fapa"].adapt(AdaptInput(st, plan, shorter, t))


def test_the_current_footstep_is_fixed_and_the_timings_bounded(template, scenes, params, solvers):
    world, plan = scenes["two-patches"]
    b = template.bounds
    for k in (120, 205, 333, 450):
        t, st = nominal("two-patches", plan, params)[k]
        problem = solvers["two-patches"]["f-fapa"].build(AdaptInput(st, plan, plan, t))
        n = problem.n
        assert n == min(3, len(plan.steps) - 1 - problem.l) + 1
        for c in (X, X + 1, Z, Z + 1):  # (18): x, y, z, θ of footstep l
            assert problem.lbx[c * n] == problem.ubx[c * n] == problem.current[0, c]
        for i in range(1, n):  # (13) on the later footsteps (unless fixed by (20))
            if problem.lbx[DS * n + i] != problem.ubx[DS * n + i]:
                assert (problem.lbx[DS * n + i], problem.ubx[DS * n + i]) == (
                    b.t_ds.low,
                    b.t_ds.high,
                )
            if problem.lbx[SS * n + i] != problem.ubx[SS * n + i]:
                assert (problem.lbx[SS * n + i], problem.ubx[SS * n + i]) == (
                    b.t_ss.low,
                    b.t_ss.high,
                )
        for i, kk in enumerate(problem.patches):  # (14): the height of the patch
            assert problem.lbx[Z * n + i + 1] == problem.ubx[Z * n + i + 1]
            if not problem.fixed[i]:
                assert problem.lbx[Z * n + i + 1] == world.patches[kk].z
        assert problem.patches == problem.candidate_patches or any(problem.fixed)


def test_an_assignment_of_the_wrong_length_is_refused(scenes, params, solvers):
    _, plan = scenes["two-patches"]
    t, st = nominal("two-patches", plan, params)[300]
    with pytest.raises(InputError, match="expected 3 patches"):
        solvers["two-patches"]["v-fapa"].build(AdaptInput(st, plan, plan, t), patches=[0])


def test_the_searches_of_one_run_share_the_problem_built_from_its_input(scenes, params, solvers):
    import numpy as np

    _, plan = scenes["two-patches"]
    t, st = nominal("two-patches", plan, params)[205]
    fapa = solvers["two-patches"]["v-fapa"]
    robust = fapa.with_margin(1.5e-3)
    at = AdaptInput(st, plan, plan, t)
    first = robust.build(at)
    assert fapa.build(at) is first  # the same input: built once (the margin is the solves')
    other = fapa.build(AdaptInput(st, plan, plan, t))  # an equal input, another run
    assert other is not first
    assert np.array_equal(other.lbx, first.lbx) and np.array_equal(other.x0, first.x0)
    assert fapa.build(at, patches=first.patches) is not fapa.build(at)  # not the same call
