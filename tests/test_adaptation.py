"""F-FAPA and V-FAPA: the feasibility guarantee, the constraints, solver agreement."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
import proxsuite
import pytest
from helpers import nominal_states

from fapa.adaptation import SOLVERS, AdaptResult, Fapa, FapaParams, transition_weight
from fapa.errors import InputError, PlanError
from fapa.mpc import IsMpc, LipState, MpcParams, build_problem, hessian, stability_row
from fapa.plan import Plan, kinematic_margin

try:  # optional: multithreaded BLAS on small IS-MPC solves is slower on a busy machine
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    threadpool_limits = None

TOL = 1e-6


@pytest.fixture(scope="module", autouse=True)
def _single_threaded_blas():
    if threadpool_limits is None:  # pragma: no cover
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def params(template):
    return MpcParams.for_robot(template)


_NOMINAL: dict[str, list[tuple[float, LipState]]] = {}


def _nominal(scene: str, plan: Plan, params: MpcParams) -> list[tuple[float, LipState]]:
    """States of a nominal IS-MPC walk along the plan, every tick (cached)."""
    if scene not in _NOMINAL:
        _NOMINAL[scene] = nominal_states(plan, params)
    return _NOMINAL[scene]


@dataclass
class Case:
    """A pushed state on a plan (the current plan may already be adapted)."""

    scene: str
    t: float
    state: LipState
    plan: Plan
    candidate: Plan
    kick: float


def _kicked(rng, scene, scenes, params, vmax=0.3, t_lo=1.0, t_hi=None) -> Case:
    """A nominal state with a CoM velocity kick in a random horizontal direction."""
    _, plan = scenes[scene]
    traj = _nominal(scene, plan, params)
    hi = len(traj) if t_hi is None else int(t_hi / params.dt)
    t, st = traj[int(rng.integers(int(t_lo / params.dt), hi))]
    ang = rng.uniform(0.0, 2.0 * math.pi)
    mag = rng.uniform(0.0, vmax)
    dv = mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    return Case(scene, t, LipState(st.com, st.com_velocity + dv, st.zmp), plan, plan, mag)


def _later(rng, case: Case, res: AdaptResult, scenes, params: MpcParams) -> Case | None:
    """A new kick 0.05–0.5 s later on the nominal walk, the plan overridden with ``res``."""
    plan = case.plan.override(res.l, res.subplan)
    _, nominal = scenes[case.scene]
    traj = _nominal(case.scene, nominal, params)
    k = round(case.t / params.dt) + int(rng.integers(5, 50))
    if k >= len(traj) - 50:
        return None
    t, st = traj[k]
    ang = rng.uniform(0.0, 2.0 * math.pi)
    mag = rng.uniform(0.0, 0.2)
    dv = mag * np.array([math.cos(ang), math.sin(ang), 0.0])
    return Case(
        case.scene, t, LipState(st.com, st.com_velocity + dv, st.zmp), plan, case.candidate, mag
    )


def _proxsuite_feasible(state: LipState, plan: Plan, t: float, params: MpcParams) -> bool:
    """Whether proxsuite (fresh solvers, tight tolerance) solves the 3 axis QPs of IS-MPC at t."""
    problem = build_problem(state, plan, t, params)
    row = stability_row(params)
    h = hessian(params)
    a = row.w[None, :] / np.linalg.norm(row.w)
    for i in range(3):
        qp = proxsuite.proxqp.dense.QP(params.C, 1, 0, True)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = 1000
        qp.settings.verbose = False
        b = np.array([problem.rhs[i] / np.linalg.norm(row.w)])
        lo, hi = problem.lower[:, i], problem.upper[:, i]
        qp.init(h, problem.gradient[:, i], a, b, None, None, None, lo, hi)
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return False
        x = np.asarray(qp.results.x)
        if np.any(x < lo - 1e-7) or np.any(x > hi + 1e-7) or abs(a @ x - b)[0] > 1e-7:
            return False
    return True


def _values(steps) -> np.ndarray:
    return np.array([[f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss] for f in steps])


@pytest.fixture(scope="module")
def solvers(template, scenes, params):
    """One F-FAPA (default) and one V-FAPA (default) per scene, built once."""
    return {
        name: {mode: Fapa(template, world, params, mode) for mode in ("f-fapa", "v-fapa")}
        for name, (world, _) in scenes.items()
    }


@pytest.fixture(scope="module")
def pushed(template, scenes, params, solvers):
    """≥ 150 pushed states on the three scenes and their F-FAPA results.

    Most are kicks on the nominal walk; after half of the adaptations found,
    another kick 0.05–0.5 s later meets the overridden plan, so that the
    current plan differs from the candidate.
    """
    rng = np.random.default_rng(2024)
    out: list[tuple[Case, AdaptResult]] = []
    for scene in ("empty", "two-patches", "stairs"):
        fapa = solvers[scene]["f-fapa"]
        for _ in range(60):
            case = _kicked(rng, scene, scenes, params)
            res = fapa.adapt(case.state, case.plan, case.candidate, case.t)
            out.append((case, res))
            if res.found and res.adapted and rng.uniform() < 0.5:
                nxt = _later(rng, case, res, scenes, params)
                if nxt is not None:
                    out.append((nxt, fapa.adapt(nxt.state, nxt.plan, nxt.candidate, nxt.t)))
    return out


def test_the_closed_form_transition_weight_is_the_sampled_sum_of_eq_9(params):
    row = stability_row(params)
    p, dt = params.P, params.dt
    alpha = np.empty(p)
    alpha[:-1] = (row.s[:-1] - row.s[1:]) / dt  # w continued by the anticipative tail
    alpha[-1] = row.s[-1] / dt
    assert np.allclose(alpha[: params.C - 1], row.w[:-1])
    k = np.arange(1, p + 1) * dt
    rng = np.random.default_rng(0)
    offsets = np.concatenate([rng.uniform(-1.0, 4.5, 300), np.round(rng.uniform(-1, 4.5, 100), 2)])
    for u in offsets:
        T = rng.uniform(0.05, 0.8)
        direct = alpha @ np.clip((k - u) / T, 0.0, 1.0)
        assert transition_weight(u, T, params) == pytest.approx(direct, abs=1e-13)
        smooth = transition_weight(u, T, params, exact=False)
        assert abs(smooth - direct) < 4e-4  # the NLP's smooth form: close, checked exactly after


def test_unknown_modes_and_solvers_are_refused_with_the_valid_names(template, scenes, params):
    world, _ = scenes["empty"]
    with pytest.raises(InputError, match="f-fapa, v-fapa"):
        Fapa(template, world, params, mode="x-fapa")
    with pytest.raises(InputError, match="bonmin"):
        Fapa(template, world, params, mode="v-fapa", solver="knitro")
    assert set(SOLVERS) == {"f-fapa", "v-fapa"}
    assert "default" in SOLVERS["f-fapa"] and "ipopt" in SOLVERS["f-fapa"]
    assert "bonmin" in SOLVERS["v-fapa"]


def test_plans_that_do_not_match_the_candidate_are_refused(scenes, params, solvers):
    _, plan = scenes["empty"]
    t, st = _nominal("empty", plan, params)[300]
    shorter = Plan(plan.steps[:-1], plan.t_init)
    with pytest.raises(PlanError, match="footsteps"):
        solvers["empty"]["f-fapa"].adapt(st, plan, shorter, t)


def test_an_undisturbed_walk_is_not_adapted(scenes, params, solvers):
    for scene in ("empty", "stairs"):
        _, plan = scenes[scene]
        traj = _nominal(scene, plan, params)
        for k in range(50, len(traj), 170):
            t, st = traj[k]
            res = solvers[scene]["f-fapa"].adapt(st, plan, plan, t)
            assert res.found, res.status
            assert not res.adapted and res.cost < 1e-10
            assert res.margin >= 0.0


def test_a_hopeless_push_is_reported_not_found_and_never_raises(scenes, params, solvers):
    _, plan = scenes["empty"]
    t, st = _nominal("empty", plan, params)[450]
    kicked = LipState(st.com, st.com_velocity + [3.0, -2.0, 0.0], st.zmp)
    for mode in ("f-fapa", "v-fapa"):
        res = solvers["empty"][mode].adapt(kicked, plan, plan, t)
        assert not res.found and not res.adapted
        assert "infeasible" in res.status
        assert math.isnan(res.cost)
        assert res.subplan == plan.subplan(res.l, len(res.subplan) - 1)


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
        assert _proxsuite_feasible(case.state, plan, case.t, params), case
    print(f"\nF-FAPA: {len(pushed)} pushed states, {found} found, not found: {dict(reasons)}")
    assert len(pushed) >= 150 and found >= 100


def _reason(status: str) -> str:
    """Bucket of a not-found status: the elastic NLP's least violation of (12)-(21)."""
    if "infeasible: least violation" in status:
        where = "(21)" if "largest on (21)" in status else "(12)/(14)"
        return f"infeasible, least violation largest on {where}"
    return status


def test_v_fapa_results_also_make_the_is_mpc_qp_feasible(scenes, params, solvers):
    rng = np.random.default_rng(5)
    found = 0
    for scene in ("two-patches", "stairs"):
        fapa = solvers[scene]["v-fapa"]
        for _ in range(30):
            case = _kicked(rng, scene, scenes, params, vmax=0.35)
            res = fapa.adapt(case.state, case.plan, case.candidate, case.t)
            if not res.found:
                continue
            found += 1
            plan = case.plan.override(res.l, res.subplan)
            assert build_problem(case.state, plan, case.t, params).feasibility.feasible()
            assert _proxsuite_feasible(case.state, plan, case.t, params)
            world, _ = scenes[scene]
            for f, k in zip(res.subplan[1:], res.patches, strict=True):
                patch = world.patches[k]
                assert patch.contains((f.x, f.y), tol=TOL) and f.z == pytest.approx(patch.z)
    assert found >= 25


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
                assert b.t_ss_min - TOL <= f.t_ss <= b.t_ss_max + TOL
            if not (i == 0 and f.t_ds == before[0].t_ds):
                assert b.t_ds_min - TOL <= f.t_ds <= b.t_ds_max + TOL
            if i == 0:
                continue
            # (12): kinematic region, height and yaw changes.
            prev = sub[i - 1]
            assert kinematic_margin(prev, f, template) >= -TOL
            assert b.dz_min - TOL <= f.z - prev.z <= b.dz_max + TOL
            assert b.dtheta_min - TOL <= f.theta - prev.theta <= b.dtheta_max + TOL
            # (14): the candidate footstep's patch, at its height.
            cand = case.candidate.steps[j]
            patch = world.patch_at((cand.x, cand.y), z=cand.z)
            assert patch is not None and res.patches[i - 1] == patch.index
            if not (i == 1 and sub[1] == before[1]):
                assert patch.contains((f.x, f.y), tol=TOL)
                assert f.z == pytest.approx(patch.z, abs=1e-12)
    assert checked >= 100


def test_ipopt_and_the_default_solver_give_the_same_adapted_plans(template, scenes, params, pushed):
    ipopts = {
        name: Fapa(template, world, params, "f-fapa", "ipopt")
        for name, (world, _) in scenes.items()
    }
    compared = 0
    for case, res in pushed[::3]:
        ref = ipopts[case.scene].adapt(case.state, case.plan, case.candidate, case.t)
        assert ref.found == res.found, (res.status, ref.status)
        if not res.found:
            continue
        compared += 1
        # ipopt ends inside a bound by up to ~1e-4 when its multiplier is ~0.
        diff = np.abs(_values(ref.subplan) - _values(res.subplan))
        assert diff.max() < 5e-4, diff
        assert ref.cost == pytest.approx(res.cost, rel=1e-4, abs=1e-8)
    assert compared >= 25


def test_v_fapa_enumeration_and_bonmin_agree_on_the_assignment_and_the_cost(
    template, scenes, params, solvers
):
    rng = np.random.default_rng(11)
    agreed = changed = 0
    for scene, count in (("two-patches", 24), ("stairs", 12)):
        world, _ = scenes[scene]
        bonmin = Fapa(template, world, params, "v-fapa", "bonmin")
        enum = solvers[scene]["v-fapa"]
        for _ in range(count):
            case = _kicked(rng, scene, scenes, params, vmax=0.3, t_lo=2.5, t_hi=6.5)
            a = enum.adapt(case.state, case.plan, case.candidate, case.t)
            b = bonmin.adapt(case.state, case.plan, case.candidate, case.t)
            assert a.found == b.found, (a.status, b.status)
            if a.found:
                assert a.patches == b.patches, (a.status, b.status)
                assert a.cost == pytest.approx(b.cost, rel=1e-4, abs=1e-8)
                candidate = case.candidate.steps[a.l + 1 : a.l + len(a.subplan)]
                changed += a.patches != tuple(
                    world.patch_at((f.x, f.y), z=f.z).index for f in candidate
                )
            agreed += 1
    assert agreed >= 20
    assert changed >= 1  # some cases did change patches


def test_v_fapa_is_never_worse_than_f_fapa(scenes, params, solvers, pushed):
    for case, res in pushed[::4]:
        if case.scene == "empty":
            continue
        v = solvers[case.scene]["v-fapa"].adapt(case.state, case.plan, case.candidate, case.t)
        if res.found:
            assert v.found and v.cost <= res.cost + 1e-9


def test_a_backward_push_at_4_5_s_moves_footstep_5_to_the_lower_patch(scenes, params, solvers):
    """Figs. 6-7: F-FAPA cannot absorb it; V-FAPA steps down onto the ground patch."""
    world, plan = scenes["two-patches"]
    assert plan.steps[5].x == pytest.approx(1.0) and plan.steps[5].z == pytest.approx(0.06)
    t, st = _nominal("two-patches", plan, params)[450]
    kicked = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
    assert not build_problem(kicked, plan, t, params).feasibility.feasible()
    f = solvers["two-patches"]["f-fapa"].adapt(kicked, plan, plan, t)
    v = solvers["two-patches"]["v-fapa"].adapt(kicked, plan, plan, t)
    assert not f.found
    assert v.found, v.status
    five = v.subplan[5 - v.l]
    lower = world.patch_at((0.0, 0.0), z=0.0)
    assert v.patches[5 - v.l - 1] == lower.index
    assert five.z == 0.0 and five.x < 0.8 and lower.contains((five.x, five.y), tol=TOL)
    new = plan.override(v.l, v.subplan)
    assert _proxsuite_feasible(kicked, new, t, params)


def test_v_fapa_keeps_a_pushed_walk_on_the_two_patches_going(scenes, params, template):
    """Closed loop: IS-MPC every 10 ms, V-FAPA every 100 ms, a backward push at 4.5 s.

    FAPA also runs on a tick whose IS-MPC problem would be infeasible.
    """
    world, candidate = scenes["two-patches"]
    fapa = Fapa(template, world, params, "v-fapa")
    mpc = IsMpc(params)
    plan = candidate
    a0 = plan.anchor(0)
    st = LipState(a0 + [0, 0, params.rest_height], np.zeros(3), a0.copy())
    for k in range(400, 800):  # from the nominal state at 4 s to 8 s
        t = k * params.dt
        if k == 400:
            st = _nominal("two-patches", candidate, params)[k][1]
        if k == 450:
            st = LipState(st.com, st.com_velocity + [-0.15, 0.0, 0.0], st.zmp)
        if k % 10 == 0 or not mpc.build(st, plan, t).feasibility.feasible():
            res = fapa.adapt(st, plan, candidate, t)
            if res.found and res.adapted:
                plan = plan.override(res.l, res.subplan)
        out = mpc.solve(mpc.build(st, plan, t))
        assert out.found, (t, out.status)
        st = st.advanced(params.eta, out.zmp_velocity, params.dt)
    assert plan.steps[5].z == 0.0 and plan.steps[5].x < 0.8  # stepped down
    assert plan.steps[6].z == pytest.approx(0.06)  # and up again


def test_prepare_builds_the_nlps_of_a_plan_ahead_of_time(template, scenes, params):
    world, plan = scenes["empty"]
    fapa = Fapa(template, world, params, "f-fapa", "sqp", FapaParams(horizon=2))
    assert fapa.prepare(plan) >= 3
