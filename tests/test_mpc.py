import numpy as np
import proxsuite
import pytest
from helpers import nominal_states

from fapa.mpc import IsMpc, LipState, MpcParams, build_problem, hessian, stability_row
from fapa.plan import rotation, walk_plan
from fapa.world import Block, build_world


@pytest.fixture(scope="module")
def params(template):
    return MpcParams.for_robot(template)


def _random_plan(rng, template):
    world = build_world([Block(2.0, 0.0, 8.0, 4.0, 0.0)], template.foot_radius)
    return walk_plan(
        [[0.0, 0.0], [rng.uniform(1.0, 2.0), rng.uniform(-0.3, 0.3)]],
        step_length=rng.uniform(0.1, 0.25),
        step_width=0.2,
        t_ds=rng.uniform(0.3, 0.5),
        t_ss=rng.uniform(0.5, 0.7),
        heights=world,
    )


_NOMINAL: dict[int, list] = {}


def _nominal(plan, params, key):
    """States of a nominal IS-MPC walk along the plan, every tick (cached)."""
    if key not in _NOMINAL:
        _NOMINAL[key] = nominal_states(plan, params)
    return _NOMINAL[key]


_PLANS: dict[int, object] = {}


def _random_case(rng, template, params, kick=0.12, offset=0.0):
    """A random plan and time, with a nominal state perturbed by a push (velocity kick)."""
    key = int(rng.integers(0, 6))
    if key not in _PLANS:
        _PLANS[key] = _random_plan(np.random.default_rng(100 + key), template)
    plan = _PLANS[key]
    traj = _nominal(plan, params, key)
    t, st = traj[int(rng.integers(0, len(traj)))]
    com = st.com + rng.normal(0, offset, 3) * [1, 1, 0.3]
    vel = st.com_velocity + rng.normal(0, kick, 3) * [1, 1, 0.2]
    return plan, t, LipState(com, vel, st.zmp.copy())


def _proxsuite_feasible(problem, params):
    """Whether proxsuite solves each axis QP (fresh solver, tight tolerance)."""
    row = stability_row(params)
    h = hessian(params)
    out = []
    for i in range(3):
        qp = proxsuite.proxqp.dense.QP(params.C, 1, 0, True)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = 300
        a = row.w[None, :] / np.linalg.norm(row.w)
        b = np.array([problem.rhs[i] / np.linalg.norm(row.w)])
        qp.init(
            h,
            problem.gradient[:, i],
            a,
            b,
            None,
            None,
            None,
            problem.lower[:, i],
            problem.upper[:, i],
        )
        qp.solve()
        st = qp.results.info.status
        out.append(st == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED)
    return np.array(out)


def test_the_stability_row_is_positive_so_the_feasibility_region_is_an_interval(params):
    row = stability_row(params)
    assert np.all(row.w > 0)
    # Σ w = s_0 / δ: the telescoping sum of docs/ismpc.md.
    assert np.isclose(row.w.sum(), row.s[0] / params.dt)


def test_proposition_1_is_exact_eq_9_holds_iff_proxsuite_finds_the_qp_feasible(template, params):
    rng = np.random.default_rng(7)
    agree = feasible = infeasible = 0
    for _ in range(80):  # 80 cases × 3 axes = 240 axis QPs
        plan, t, state = _random_case(rng, template, params, kick=0.1, offset=0.01)
        problem = build_problem(state, plan, t, params)
        margins = problem.feasibility.margins
        solved = _proxsuite_feasible(problem, params)
        for i in range(3):
            if abs(margins[i]) < 1e-6:
                continue  # numerically on the boundary
            assert (margins[i] >= 0) == solved[i], (margins[i], solved[i])
            agree += 1
            feasible += int(solved[i])
            infeasible += int(not solved[i])
    assert agree >= 200
    assert feasible >= 40 and infeasible >= 20  # both sides of the boundary were exercised


def test_the_structured_backend_and_proxsuite_give_the_same_solutions(template, params):
    rng = np.random.default_rng(3)
    structured = IsMpc(params, solver="structured")
    prox = IsMpc(params, solver="proxsuite")
    prox_tight = IsMpc(
        MpcParams.for_robot(template, eps_abs=1e-9, max_iter=300), solver="proxsuite"
    )
    compared = 0
    for _ in range(40):
        plan, t, state = _random_case(rng, template, params, kick=0.02)
        problem = structured.build(state, plan, t)
        if problem.feasibility.margin < 1e-3:
            continue  # the comparison is about solutions; feasibility has its own test
        a = structured.solve(problem)
        b = prox_tight.solve(problem)
        assert a.found and b.found, (a.status, b.status)
        if a.found:
            # proxsuite is iterative (eps_abs 1e-9 on the scaled problem): 10 µm on the
            # predicted ZMP, which is flattest at the end of the horizon.
            np.testing.assert_allclose(a.zmp_prediction, b.zmp_prediction, atol=1e-5)
            np.testing.assert_allclose(a.zmp_velocity, b.zmp_velocity, atol=1e-4)
            compared += 1
        structured.reset()
    assert compared >= 10
    assert prox.solve(problem).found


def _solved_random_cases(template, params, seed, count, kick, relax=False):
    """(problem, result) of ``count`` random cases, each built and solved by IS-MPC."""
    rng = np.random.default_rng(seed)
    mpc = IsMpc(params)
    for _ in range(count):
        plan, t, state = _random_case(rng, template, params, kick=kick)
        problem = mpc.build(state, plan, t)
        yield problem, mpc.solve(problem, relax=relax)


def _zmp_in_the_box_frame(problem, res):
    """The predicted ZMPs in the frame of the moving box, asserted within its bounds."""
    x = res.zmp_prediction - problem.origin
    x[:, :2] = x[:, :2] @ rotation(problem.yaw)
    assert np.all(x >= problem.lower - 1e-7) and np.all(x <= problem.upper + 1e-7)
    return x


def test_a_solution_respects_the_box_and_the_stability_constraint(template, params):
    row = stability_row(params)
    checked = 0
    for problem, res in _solved_random_cases(template, params, seed=11, count=30, kick=0.03):
        if not res.found:
            continue
        x = _zmp_in_the_box_frame(problem, res)
        lhs = row.w @ (x - problem.x0[:, 2])
        np.testing.assert_allclose(lhs, problem.feasibility.value, atol=1e-8)
        checked += 1
    assert checked >= 10


def test_an_infeasible_problem_is_reported_not_used(template, params):
    world = build_world([Block(2.0, 0.0, 8.0, 4.0, 0.0)], template.foot_radius)
    plan = walk_plan([[0, 0], [2, 0]], 0.25, 0.2, 0.4, 0.6, heights=world)
    box = plan.anchor(0)
    state = LipState(box + [0, 0, params.rest_height], np.array([1.5, 0.0, 0.0]), box.copy())
    for backend in ("structured", "proxsuite"):
        res = IsMpc(params, solver=backend).solve(build_problem(state, plan, 0.0, params))
        assert not res.found
        assert "SOLVED" != res.status[0]
        assert np.all(res.zmp_velocity == 0)


def test_the_relaxed_solution_keeps_the_zmp_bounds_and_violates_8_least(template, params):
    """With relax, an infeasible QP gives the solution of (8) clipped into the region (9)."""
    row = stability_row(params)
    relaxed = 0
    cases = _solved_random_cases(template, params, seed=5, count=40, kick=0.3, relax=True)
    for problem, res in cases:
        if res.found:
            assert not res.relaxed
            continue
        assert res.relaxed and res.usable
        assert res.feasibility.margin < 0  # the original problem's region is reported
        x = _zmp_in_the_box_frame(problem, res)
        # (8) is violated by exactly the distance of its value to the interval (9)
        lhs = row.w @ (x - problem.x0[:, 2])
        f = problem.feasibility
        nearest = np.clip(f.value, f.lower, f.upper)
        np.testing.assert_allclose(lhs, nearest, atol=2e-4)  # 0.1 mm inside (9)
        relaxed += 1
    assert relaxed >= 5
