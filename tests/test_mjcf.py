"""The Talos MuJoCo model is built from the installed example-robot-data URDF."""

from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from fapa import robot_model
from fapa.errors import RobotError
from fapa.robot import load_robot
from fapa.sim import mjcf
from fapa.world import Block

BLOCKS = (Block(1.0, 0.0, 0.4, 1.0, 0.1), Block(1.4, 0.0, 0.4, 1.0, 0.2, 0.3))


@pytest.fixture(scope="module")
def model(talos):
    return mjcf.build_model(talos, BLOCKS)


def test_model_has_the_talos_dimensions(model):
    assert (model.nq, model.nv, model.nu) == (39, 38, 32)
    free = model.jnt_type == mujoco.mjtJoint.mjJNT_FREE
    assert free.sum() == 1
    assert model.body(model.jnt_bodyid[np.argmax(free)]).name == "base_link"


def test_total_mass_matches_pinocchio(talos, model):
    pin_model = pin.buildModelFromUrdf(
        str(robot_model.urdf_file(robot_model.model_config(talos))), pin.JointModelFreeFlyer()
    )
    mass = float(model.body_subtreemass[0])
    assert mass == pytest.approx(pin.computeTotalMass(pin_model), abs=0.1)
    assert mass == pytest.approx(talos.mass, abs=0.1)


def test_every_link_stays_a_body(model):
    for name in ("base_link", "left_sole_link", "right_sole_link", "torso_2_link"):
        assert model.body(name).id > 0


def test_generated_xml_has_no_package_or_absolute_paths(talos):
    xml = mjcf.build_spec(talos, BLOCKS).to_xml()
    assert "package://" not in xml
    assert str(robot_model.robots_data_dir()) not in xml


def test_one_servo_per_joint_with_the_configured_gains(talos, model):
    cfg = robot_model.model_config(talos)
    for a in range(model.nu):
        joint = model.joint(model.actuator_trnid[a, 0]).name
        group = cfg.servo_for(joint)
        assert model.actuator_gainprm[a, 0] == pytest.approx(group.kp)
        assert -model.actuator_biasprm[a, 2] == pytest.approx(group.kv)
        assert model.actuator_forcelimited[a]


def test_terrain_box_tops_are_at_the_block_heights(model):
    for i, block in enumerate(BLOCKS):
        g = model.geom(f"block_{i}")
        assert model.geom_pos[g.id][2] + model.geom_size[g.id][2] == pytest.approx(block.z)
        assert model.geom_size[g.id][:2] == pytest.approx([block.lx / 2, block.ly / 2])
        yaw = 2 * np.arctan2(model.geom_quat[g.id][3], model.geom_quat[g.id][0])
        assert yaw == pytest.approx(block.yaw)


def test_sole_boxes_have_the_sole_rectangle(talos, model):
    for name in (mjcf.LEFT_SOLE_GEOM, mjcf.RIGHT_SOLE_GEOM):
        size = model.geom_size[model.geom(name).id]
        assert 2 * size[:2] == pytest.approx([talos.foot_length, talos.foot_width])


def test_no_self_contact_at_the_walking_posture(talos, model):
    data = mujoco.MjData(model)
    cfg = robot_model.model_config(talos)
    for name, value in cfg.posture:
        data.qpos[model.joint(name).qposadr[0]] = value
    data.qpos[2] = 2.0  # far above the terrain
    mujoco.mj_forward(model, data)
    pairs = [
        (model.body(model.geom_bodyid[c.geom1]).name, model.body(model.geom_bodyid[c.geom2]).name)
        for c in data.contact[: data.ncon]
    ]
    assert pairs == []


def test_no_self_contact_at_the_half_sitting_posture(model):
    import example_robot_data

    loaded = example_robot_data.load("talos")
    data = mujoco.MjData(model)
    for j in range(2, loaded.model.njoints):
        name = loaded.model.names[j]
        data.qpos[model.joint(name).qposadr[0]] = loaded.q0[loaded.model.joints[j].idx_q]
    data.qpos[2] = 2.0
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


def test_visual_meshes_come_with_their_bodies(model):
    meshes = mjcf.visual_meshes(model)
    assert len(meshes) > 30
    bodies = {m.body_name for m in meshes}
    assert {"base_link", "leg_left_6_link", "arm_right_7_link"} <= bodies
    for m in meshes:
        assert m.vertices.shape[1] == 3 and m.faces.shape[1] == 3
        assert m.faces.max() < len(m.vertices)
        assert m.quaternion.shape == (4,)


def test_build_is_fast_enough(talos):
    start = time.perf_counter()
    mjcf.build_model(talos)
    assert time.perf_counter() - start < 2.0


def test_a_robot_without_model_table_is_rejected():
    with pytest.raises(RobotError, match="no \\[model\\] table"):
        mjcf.build_model(load_robot("template"))


def test_a_bad_block_is_rejected(talos):
    with pytest.raises(RobotError, match="size"):
        mjcf.build_model(talos, [Block(0.0, 0.0, 0.0, 1.0, 0.1)])


def test_soles_and_terrain_get_the_configured_contact_softness(talos, model):
    solref = robot_model.model_config(talos).contact_solref
    assert solref == (0.005, 1.0)
    for name in (mjcf.LEFT_SOLE_GEOM, mjcf.RIGHT_SOLE_GEOM, "block_0", mjcf.GROUND_GEOM):
        np.testing.assert_allclose(model.geom_solref[model.geom(name).id], solref)


def test_leg_servos_have_softer_swing_gains(talos):
    cfg = robot_model.model_config(talos)
    knee, shoulder = cfg.servo_for("leg_left_4_joint"), cfg.servo_for("arm_left_1_joint")
    assert knee.swing_kp is not None and knee.swing_kp < knee.kp
    assert shoulder.swing_kp is None


def _touch(model: mujoco.MjModel, a: int, b: int) -> bool:
    """MuJoCo's contact filter on the contact bits of geoms a and b."""
    ta, ca = model.geom_contype[a], model.geom_conaffinity[a]
    tb, cb = model.geom_contype[b], model.geom_conaffinity[b]
    return bool((ta & cb) or (tb & ca))


def _collision_geom(model: mujoco.MjModel, body: str) -> int:
    """The first collision geom of a body."""
    b = model.body(body).id
    return next(
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == b and model.geom_group[g] == mjcf.COLLISION_GROUP
    )


def test_only_the_self_collision_bodies_touch_each_other(model):
    thigh, shin = (
        _collision_geom(model, "leg_left_3_link"),
        _collision_geom(model, "leg_right_4_link"),
    )
    arm, torso = _collision_geom(model, "arm_left_4_link"), _collision_geom(model, "torso_2_link")
    block = model.geom("block_0").id
    assert _touch(model, thigh, shin)  # the legs meet each other
    assert not _touch(model, arm, torso) and not _touch(model, arm, thigh)
    assert _touch(model, arm, block) and _touch(model, torso, block)  # a fall on the arm counts


def test_a_malformed_self_collision_pattern_is_rejected(talos):
    extra = {**talos.extra, "model": {**talos.extra["model"], "self_collision": "leg_(.*"}}
    with pytest.raises(RobotError, match="self_collision: not a regular expression"):
        robot_model.model_config(replace(talos, extra=extra))
