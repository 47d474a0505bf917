"""The IK's QP pieces against mink's own: objective, joint limits as bounds, the solvers."""

from __future__ import annotations

import mink
import numpy as np
import pytest

from fapa.errors import InputError
from fapa.ik import JointLimits, LinearTask, PostureTask, objective, solve_qp
from fapa.sim import mjcf


@pytest.fixture(scope="module")
def model(talos):
    return mjcf.build_model(talos)


def _configuration(model, rng):
    """A configuration with every limited joint drawn across its range and a little beyond."""
    conf = mink.Configuration(model)
    q = conf.q.copy()
    limited = np.flatnonzero(model.jnt_limited)
    for j in limited:
        lo, hi = model.jnt_range[j]
        q[model.jnt_qposadr[j]] = rng.uniform(lo - 0.05, hi + 0.05)
    conf.update(q)
    return conf


def test_the_bounds_are_the_box_of_minks_limit_rows(model):
    rng = np.random.default_rng(0)
    vmax = {model.joint(int(j)).name: 2.0 + j % 3 for j in range(1, model.njnt)}
    limits = JointLimits(model, 0.5, vmax)
    position = mink.ConfigurationLimit(model, gain=0.5)
    velocity = mink.VelocityLimit(model, vmax)
    dt = 0.01
    for _ in range(20):
        conf = _configuration(model, rng)
        lower, upper = limits.bounds(conf.q, dt)
        rows = [
            position.compute_qp_inequalities(conf, dt),
            velocity.compute_qp_inequalities(conf, dt),
        ]
        G = np.vstack([r.G for r in rows])
        h = np.concatenate([r.h for r in rows])
        # every Δq in the box meets every row, and each bound is some row's value
        for i in range(model.nv):
            up, down = G[:, i] > 0, G[:, i] < 0
            assert upper[i] == (h[up].min() if up.any() else JointLimits.INF)
            assert lower[i] == ((-h[down]).max() if down.any() else -JointLimits.INF)
        assert (np.abs(G).sum(axis=1) == 1).all()  # selection rows: the box is the same set


def test_the_objective_is_minks(model, talos):
    rng = np.random.default_rng(1)
    conf = _configuration(model, rng)
    com = LinearTask(np.full(3, 10.0))
    com.set(rng.normal(size=(3, model.nv)), rng.normal(size=3), np.full(3, 10.0))
    posture = PostureTask(model, cost=np.ones(model.nv), gain=0.05)
    posture.set_target(conf.q + 0.01)
    tasks = [com, posture]
    H, c = objective(conf, tasks, 1e-6)
    problem = mink.build_ik(conf, tasks, 0.01, 1e-6, limits=[])
    np.testing.assert_array_equal(H, problem.P)
    np.testing.assert_array_equal(c, problem.q)


def _kkt_residual(H, c, lower, upper, x):
    """Largest violation of the bound-constrained QP's optimality conditions at x."""
    grad = H @ x + c
    # at a lower bound the gradient may push down only, at an upper bound up only
    at_lo, at_hi = np.isclose(x, lower, atol=1e-9), np.isclose(x, upper, atol=1e-9)
    free = ~(at_lo | at_hi)
    return max(
        np.abs(grad[free]).max(initial=0.0),
        np.maximum(-grad[at_lo], 0.0).max(initial=0.0),
        np.maximum(grad[at_hi], 0.0).max(initial=0.0),
        np.maximum(lower - x, 0.0).max(),
        np.maximum(x - upper, 0.0).max(),
    )


@pytest.mark.parametrize("seed", range(5))
def test_daqp_solves_the_bounded_qp_exactly(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(12, 8))
    H, c = a.T @ a + np.eye(8), rng.normal(size=8)
    lower, upper = np.full(8, -0.1), np.full(8, 0.1)
    lower[:2], upper[:2] = -JointLimits.INF, JointLimits.INF
    x = solve_qp(H, c, lower, upper, "daqp")
    assert (np.abs(x[2:]) >= 0.1 - 1e-12).any()  # some bound is active
    assert _kkt_residual(H, c, lower, upper, x) < 1e-9
    # through qpsolvers (proxqp, to its own looser tolerance) the same step
    np.testing.assert_allclose(solve_qp(H, c, lower, upper, "proxqp"), x, atol=1e-4)


def test_a_model_with_a_ball_joint_is_refused():
    import mujoco

    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b")
    body.add_joint(type=mujoco.mjtJoint.mjJNT_BALL, range=[0, 1.0])
    body.add_geom(size=[0.1, 0, 0])
    spec.compiler.degree = False
    model = spec.compile()
    with pytest.raises(InputError, match="hinge and slide"):
        JointLimits(model, 0.5, {})
