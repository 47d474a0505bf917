"""V-FAPA by enumeration: feasible results, never worse than F-FAPA, Figs. 6-7."""

from __future__ import annotations

import numpy as np
import pytest

from fapa.adaptation import AdaptInput, make_fapa
from fapa.mpc import IsMpc, LipState, build_problem

from .cases import TOL, kicked, nominal, proxsuite_feasible


def test_v_fapa_results_also_make_the_is_mpc_qp_feasible(scenes, params, solvers):
    rng = np.random.default_rng(5)
    found = 0
    for scene in ("two-patches", "stairs"):
        fapa = solvers[scene]["v-fapa"]
        for _ in range(30):
            case = kicked(rng, scene, scenes, params, vmax=0.35)
            res = fapa.adapt(case.at)
            if not res.found:
                continue
            found += 1
            plan = case.plan.override(res.l, res.subplan)
            assert build_problem(case.state, plan, case.t, params).feasibility.feasible()
            assert proxsuite_feasible(case.state, plan, case.t, params)
            world, _ = scenes[scene]
            for f, k in zip(res.subplan[1:], res.patches, strict=True):
                patch = world.patches[k]
                assert patch.contains((f.x, f.y), tol=TOL) and f.z == pytest.approx(patch.z)
    assert found >= 25


def test_v_fapa_is_never_worse_than_f_fapa(scenes, params, solvers, pushed):
    for case, res in pushed[::4]:
        if case.scene == "empty":
            continue
        v = solvers[case.scene]["v-fapa"].adapt(case.at)
        if res.found:
            assert v.found and v.cost <= res.cost + 1e-9


def test_a_backward_push_at_4_5_s_moves_footstep_5_to_the_lower_patch(scenes, params, solvers):
    """Figs. 6-7: F-FAPA cannot absorb it; V-FAPA steps down onto the ground patch."""
    world, plan = scenes["two-patches"]
    assert plan.steps[5].x == pytest.approx(1.0) and plan.steps[5].z == pytest.approx(0.06)
    t, st = nominal("two-patches", plan, params)[450]
    pushed_state = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    assert not build_problem(pushed_state, plan, t, params).feasibility.feasible()
    f = solvers["two-patches"]["f-fapa"].adapt(AdaptInput(pushed_state, plan, plan, t))
    v = solvers["two-patches"]["v-fapa"].adapt(AdaptInput(pushed_state, plan, plan, t))
    assert not f.found
    assert v.found, v.status
    five = v.subplan[5 - v.l]
    lower = world.patch_at((0.0, 0.0), z=0.0)
    assert v.patches[5 - v.l - 1] == lower.index
    assert five.z == 0.0 and five.x < 0.8 and lower.contains((five.x, five.y), tol=TOL)
    new = plan.override(v.l, v.subplan)
    assert proxsuite_feasible(pushed_state, new, t, params)


def test_v_fapa_keeps_a_pushed_walk_on_the_two_patches_going(scenes, params, template):
    """Closed loop: IS-MPC every 10 ms, V-FAPA every 100 ms, a backward push at 4.5 s.

    FAPA also runs on a tick whose IS-MPC problem would be infeasible.
    """
    world, candidate = scenes["two-patches"]
    fapa = make_fapa(template, world, params, "v-fapa")
    mpc = IsMpc(params)
    plan = candidate
    a0 = plan.anchor(0)
    st = LipState(a0 + [0, 0, params.rest_height], np.zeros(3), a0.copy())
    for k in range(400, 800):  # from the nominal state at 4 s to 8 s
        t = k * params.dt
        if k == 400:
            st = nominal("two-patches", candidate, params)[k][1]
        if k == 450:
            st = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
        if k % 10 == 0 or not mpc.build(st, plan, t).feasibility.feasible():
            res = fapa.adapt(AdaptInput(st, plan, candidate, t))
            if res.found and res.adapted:
                plan = plan.override(res.l, res.subplan)
        out = mpc.solve(mpc.build(st, plan, t))
        assert out.found, (t, out.status)
        st = st.advanced(params.eta, out.zmp_velocity, params.dt)
    assert plan.steps[5].z == 0.0 and plan.steps[5].x < 0.8  # stepped down
    assert plan.steps[6].z == pytest.approx(0.06)  # and up again
