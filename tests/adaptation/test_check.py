"""The independent check: a reported plan keeps (12)–(20) and makes the IS-MPC QP feasible."""

from __future__ import annotations

from collections import Counter

import pytest

from fapa.adaptation import AdaptInput, make_fapa
from fapa.mpc import LipState, build_problem
from fapa.plan import kinematic_margin

from .cases import TOL, nominal, proxsuite_feasible


def test_fapa_makes_the_next_is_mpc_qp_feasible_whenever_it_reports_success(scenes, params, pushed):
    """The paper's guarantee, checked directly with proxsuite and Prop. 1."""
    found = 0
    reasons: Counter[str] = Counter()
    for case, res in pushed:
        if not res.found:
            reasons[_reason(res.status)] += 1
            continue
        found += 1
        plan = case.plan.override(res.l, res.subplan)
        problem = build_problem(case.state, plan, case.t, params)
        assert problem.feasibility.feasible(), (case, problem.feasibility.margins)
        assert problem.feasibility.margin == pytest.approx(res.margin, abs=1e-12)
        assert proxsuite_feasible(case.state, plan, case.t, params), case
    print(f"\nF-FAPA: {len(pushed)} pushed states, {found} found, not found: {dict(reasons)}")
    assert len(pushed) >= 150 and found >= 100


def _reason(status: str) -> str:
    """Bucket of a not-found status: the elastic NLP's least violation of (12)-(21)."""
    if "infeasible: least violation" in status:
        where = "(21)" if "largest on (21)" in status else "(12)/(14)"
        return f"infeasible, least violation largest on {where}"
    return status


def test_an_adapted_subplan_satisfies_the_constraints_12_to_20(template, scenes, params, pushed):
    b = template.bounds
    checked = 0
    for case, res in pushed:
        if not res.found:
            continue
        checked += 1
        world, _ = scenes[case.scene]
        l, sub = res.l, res.subplan
        n = len(sub)
        assert n == min(3, len(case.plan.steps) - 1 - l) + 1
        before = case.plan.steps[l : l + n]
        phase = case.plan.phase_at(case.t)
        assert phase.step == l
        # (18): the current footstep keeps its pose.
        assert (sub[0].x, sub[0].y, sub[0].z, sub[0].theta) == (
            before[0].x,
            before[0].y,
            before[0].z,
            before[0].theta,
        )
        # (19): in single support the double support is past.
        if not phase.in_double_support:
            assert sub[0].t_ds == before[0].t_ds
        # (20): close to touchdown the next footstep is fixed.
        remaining = phase.t_start + before[0].duration - case.t
        if n > 1 and remaining < 0.1:
            assert sub[1] == before[1]
        # The current phase does not end in the past.
        new_phase = case.plan.override(l, sub).phase_at(case.t)
        assert (new_phase.step, new_phase.in_double_support) == (l, phase.in_double_support)
        for i, f in enumerate(sub):
            j = l + i
            assert f.side == before[i].side
            # (13), the final standing phase exempt (and unchanged).
            if j == len(case.plan.steps) - 1:
                assert f.t_ss == before[i].t_ss
            elif not (i == 0 and f.t_ss == before[0].t_ss):
                assert b.t_ss.contains(f.t_ss, TOL)
            if not (i == 0 and f.t_ds == before[0].t_ds):
                assert b.t_ds.contains(f.t_ds, TOL)
            if i == 0:
                continue
            # (12): kinematic region, height and yaw changes.
            prev = sub[i - 1]
            assert kinematic_margin(prev, f, template) >= -TOL
            assert b.dz.contains(f.z - prev.z, TOL)
            assert b.dtheta.contains(f.theta - prev.theta, TOL)
            # (14): the candidate footstep's patch, at its height.
            cand = case.candidate.steps[j]
            patch = world.patch_at((cand.x, cand.y), z=cand.z)
            assert patch is not None and res.patches[i - 1] == patch.index
            if not (i == 1 and sub[1] == before[1]):
                assert patch.contains((f.x, f.y), tol=TOL)
                assert f.z == pytest.approx(patch.z, abs=1e-12)
    assert checked >= 100


def test_the_check_rejects_a_changed_fixed_entry_a_footstep_off_its_patch_or_infeasible(
    template, scenes, params, solvers
):
    world, plan = scenes["two-patches"]
    t, st = nominal("two-patches", plan, params)[300]
    fapa = solvers["two-patches"]["f-fapa"]
    problem = fapa.build(AdaptInput(st, plan, plan, t))
    current = problem.current_subplan
    why, margins = fapa.check(problem, current)
    assert why == "" and margins is not None and margins.min() >= 0.0
    i = next(i for i in range(1, problem.n) if not problem.fixed[i - 1])
    raised = list(current)
    f = raised[i]
    raised[i] = type(f)(f.x, f.y, f.z + 0.01, f.theta, f.t_ds, f.t_ss, f.side)
    why, margins = fapa.check(problem, raised)  # F-FAPA: the heights are fixed by (14)
    assert why == "a fixed component changed" and margins is None
    free = make_fapa(template, world, params, "v-fapa", "bonmin").build(
        AdaptInput(st, plan, plan, t)
    )
    why, margins = fapa.check(free, raised)  # the big-M problem: heights are variables
    assert why == f"footstep {problem.l + i}: off patch {free.patches[i - 1]} (14)"
    assert margins is None
    pushed = LipState(st.com, st.com_velocity + [3.0, -2.0, 0.0], st.zmp)
    problem = fapa.build(AdaptInput(pushed, plan, plan, t))
    why, margins = fapa.check(problem, current)
    assert "IS-MPC infeasible" in why and margins is not None and margins.min() < 0.0
