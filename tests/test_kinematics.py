"""The whole-body IK and the Pinocchio centroidal bridge on the Talos MuJoCo model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fapa import robot_model
from fapa.errors import InputError
from fapa.kinematics import (
    SoleReference,
    WholeBodyController,
    WholeBodyReference,
    mean_yaw,
    rotation_error,
    yaw_rotation,
)
from fapa.sim import mjcf

LEFT = SoleReference(np.array([0.0, 0.1, 0.0]))
RIGHT = SoleReference(np.array([0.0, -0.1, 0.0]))


@pytest.fixture(scope="module")
def model(talos):
    return mjcf.build_model(talos)


@pytest.fixture(scope="module")
def controller(model, talos):
    return WholeBodyController(model, talos)


@pytest.fixture(scope="module")
def standing(controller, talos):
    return controller.initial_configuration(LEFT, RIGHT, talos.com_height)


def _standing_data(model, standing):
    """MjData at the standing configuration, its kinematics and subtree CoMs computed."""
    data = mujoco.MjData(model)
    data.qpos[:] = standing
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data


def _random_state(model, rng):
    q = model.qpos0.copy()
    q[:3] = rng.uniform(-1, 1, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    for j in range(1, model.njnt):
        lo, hi = model.jnt_range[j]
        q[model.jnt_qposadr[j]] = rng.uniform(lo, hi)
    v = rng.normal(size=model.nv)
    return q, v


def test_pinocchio_com_equals_mujoco_subtree_com(model, controller):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(model)
    for _ in range(5):
        q, v = _random_state(model, rng)
        data.qpos[:] = q
        data.qvel[:] = v
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        com, vcom = controller.pinocchio.com(q, v)
        np.testing.assert_allclose(com, data.subtree_com[1], atol=1e-9)
        np.testing.assert_allclose(vcom, data.subtree_linvel[1], atol=1e-9)


def test_pinocchio_com_velocity_is_the_derivative_of_the_com(model, controller):
    rng = np.random.default_rng(1)
    q, v = _random_state(model, rng)
    h = 1e-6
    q2 = q.copy()
    mujoco.mj_integratePos(model, q2, v, h)
    c1, vcom = controller.pinocchio.com(q, v)
    c2, _ = controller.pinocchio.com(q2, v)
    np.testing.assert_allclose((c2 - c1) / h, vcom, atol=1e-4)


def test_pinocchio_mass_is_the_robot_mass(controller, talos):
    assert controller.pinocchio.mass == pytest.approx(talos.mass, abs=1e-3)


def test_initial_configuration_puts_the_soles_flat_on_their_targets(
    model, controller, standing, talos
):
    data = _standing_data(model, standing)
    for site, ref in ((robot_model.LEFT_SOLE_SITE, LEFT), (robot_model.RIGHT_SOLE_SITE, RIGHT)):
        np.testing.assert_allclose(data.site(site).xpos, ref.position, atol=1e-4)
        assert data.site(site).xmat[8] == pytest.approx(1.0, abs=1e-6)
    com = data.subtree_com[1]
    assert com[2] == pytest.approx(talos.com_height, abs=1e-4)
    np.testing.assert_allclose(com[:2], 0.0, atol=1e-4)
    knee = standing[model.joint("leg_left_4_joint").qposadr[0]]
    assert knee > 0.5  # the walking posture has bent knees


def _step(model, q, velocity, dt):
    q = q.copy()
    mujoco.mj_integratePos(model, q, velocity, dt)
    return q


def test_one_ik_step_reduces_the_com_and_swing_sole_errors(model, controller, standing):
    data = _standing_data(model, standing)
    com = data.subtree_com[1].copy()
    right = data.site(robot_model.RIGHT_SOLE_SITE).xpos.copy()
    ref = WholeBodyReference(
        com=com + np.array([0.0, 0.02, -0.01]),
        com_velocity=np.zeros(3),
        left=LEFT,
        right=SoleReference(right + np.array([0.02, 0.0, 0.03])),
        support="left",
    )
    dt = 0.01
    sol = controller.solve(standing, ref, dt)
    assert sol.found and sol.velocity.shape == (model.nv,)
    after = controller.solve(_step(model, standing, sol.velocity, dt), ref, dt)
    assert np.linalg.norm(after.com_error) < 0.9 * np.linalg.norm(sol.com_error)
    assert np.linalg.norm(after.right_error[:3]) < 0.9 * np.linalg.norm(sol.right_error[:3])
    # the stance sole does not move
    assert np.linalg.norm(after.left_error[:3]) < 1e-3


def test_feed_forward_velocity_moves_the_com(model, controller, standing):
    data = _standing_data(model, standing)
    com = data.subtree_com[1].copy()
    v = np.array([0.1, 0.0, 0.0])
    ref = WholeBodyReference(com=com, com_velocity=v, left=LEFT, right=RIGHT)
    sol = controller.solve(standing, ref, 0.01)
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSubtreeCom(model, data, jac, 1)
    np.testing.assert_allclose(jac @ sol.velocity, v, atol=0.01)


def test_joint_velocity_and_position_limits_are_respected(model, controller, standing):
    # an unreachable CoM target asks for more than the joints allow
    ref = WholeBodyReference(
        com=np.array([0.5, 0.3, 0.3]), com_velocity=np.zeros(3), left=LEFT, right=RIGHT
    )
    dt = 0.01
    q = standing.copy()
    vmax = controller.pinocchio.velocity_limits()
    for _ in range(30):
        sol = controller.solve(q, ref, dt)
        for name, limit in vmax.items():
            dof = model.joint(name).dofadr[0]
            assert abs(sol.velocity[dof]) <= limit * (1 + 1e-6) + 1e-9
        q = _step(model, q, sol.velocity, dt)
        for j in range(1, model.njnt):
            lo, hi = model.jnt_range[j]
            assert lo - 1e-6 <= q[model.jnt_qposadr[j]] <= hi + 1e-6


def test_bad_inputs_are_rejected(controller, standing):
    ref = WholeBodyReference(com=np.zeros(3), com_velocity=np.zeros(3), left=LEFT, right=RIGHT)
    with pytest.raises(InputError, match="dt"):
        controller.solve(standing, ref, 0.0)
    with pytest.raises(InputError, match="qpos"):
        controller.solve(standing[:10], ref, 0.01)
    with pytest.raises(InputError, match="support"):
        WholeBodyReference(np.zeros(3), np.zeros(3), LEFT, RIGHT, support="both")  # type: ignore[arg-type]  # the invalid value under test
    with pytest.raises(InputError, match="3 finite"):
        SoleReference(np.zeros(2))
    with pytest.raises(InputError, match="ZMP"):
        WholeBodyReference(np.zeros(3), np.zeros(3), LEFT, RIGHT, zmp=np.array([0.0, np.nan, 0.0]))


def test_rotation_helpers():
    assert mean_yaw(3.0, -3.0) == pytest.approx(np.pi, abs=1e-9) or mean_yaw(
        3.0, -3.0
    ) == pytest.approx(-np.pi, abs=1e-9)
    err = rotation_error(yaw_rotation(0.3), yaw_rotation(0.1))
    np.testing.assert_allclose(err, [0.0, 0.0, 0.2], atol=1e-12)
