"""The robots of robots/: the Unitree G1 model as example-robot-data ships it, and the same
closed-loop walk on every full-body robot (a new robot folder is tested by adding it)."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from helpers import assert_landed_on_plan

from fapa import robot_model
from fapa.errors import InputError, PlanError, RobotError
from fapa.kinematics import SoleReference, WholeBodyReference
from fapa.robot import GRAVITY, GaitBounds, Interval, available_robots, load_robot
from fapa.run import RunConfig, run
from fapa.scene import available_scenes, load_scene
from fapa.sim import mjcf
from fapa.sim.fullbody import FullBodyPlant

FULL_BODY = [name for name in available_robots() if "model" in load_robot(name).extra]
"""Every robot folder with a [model] table: a full-body MuJoCo robot."""

STAND_SAG = 5e-4  # [m] CoM sag after the plant's settling stand (≈ 0.1 mm measured)
STAND_BIAS = 2e-3  # [m] CoM estimate's bias with noisy sensors (≈ 1 mm measured)
STAND_SWAY = 0.01  # [m/s] RMS horizontal CoM velocity of the true CoM standing still


def test_the_full_body_robots_include_talos_and_g1():
    assert {"talos", "g1"} <= set(FULL_BODY)
    assert "template" not in FULL_BODY


# --------------------------------------------------------------------------- Unitree G1


@pytest.fixture(scope="module")
def g1_model(g1):
    return mjcf.build_model(g1)


def test_g1_is_the_example_robot_data_model(g1, g1_model):
    import example_robot_data

    reference = example_robot_data.load("g1").model  # free flyer: nq 36, nv 35
    assert (reference.nq, reference.nv) == (36, 35)
    assert (g1_model.nq, g1_model.nv, g1_model.nu) == (36, 35, 29)
    mass = pin.computeTotalMass(reference)
    assert mass == pytest.approx(33.34, abs=0.005)
    assert g1_model.body_subtreemass[0] == pytest.approx(mass, abs=1e-4)
    assert g1.mass == pytest.approx(mass, abs=1e-4)
    joints = {
        g1_model.joint(j).name
        for j in range(g1_model.njnt)
        if g1_model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
    }
    assert joints == set(reference.names[2:])  # universe and the free flyer excluded


def test_g1_has_one_free_joint_on_the_pelvis(g1_model):
    free = np.nonzero(g1_model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
    assert len(free) == 1
    assert g1_model.body(g1_model.jnt_bodyid[free[0]]).name == "pelvis"


def test_g1_sole_frame_is_on_the_bottom_of_the_foot(g1, g1_model):
    """The added sole link sits on the plane of the foot's contact spheres, below the ankle."""
    data = mujoco.MjData(g1_model)
    mujoco.mj_forward(g1_model, data)
    cfg = robot_model.model_config(g1)
    for sole_name in (cfg.left_sole_body, cfg.right_sole_body):
        sole = g1_model.body(sole_name).id
        foot = g1_model.body_parentid[sole]
        rot, origin = data.xmat[sole].reshape(3, 3), data.xpos[sole]
        bottoms = [
            ((data.geom_xpos[g] - origin) @ rot)[2] - g1_model.geom_size[g][0]
            for g in range(g1_model.ngeom)
            if g1_model.geom_bodyid[g] == foot
            and g1_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        assert len(bottoms) == 4
        assert np.allclose(bottoms, 0.0, atol=1e-9)
        box = g1_model.geom(mjcf.LEFT_SOLE_GEOM if "left" in sole_name else mjcf.RIGHT_SOLE_GEOM)
        assert g1_model.geom_bodyid[box.id] == sole
        # the box bottom face is the sole plane
        assert g1_model.geom_pos[box.id][2] - g1_model.geom_size[box.id][2] == pytest.approx(0.0)


def test_g1_pinocchio_model_has_the_sole_frames(g1, g1_model):
    from fapa.kinematics import PinocchioCentroidal

    pc = PinocchioCentroidal(g1_model, g1)
    cfg = robot_model.model_config(g1)
    data = mujoco.MjData(g1_model)
    mujoco.mj_forward(g1_model, data)
    q, _ = pc.to_pinocchio(data.qpos)
    pin.framesForwardKinematics(pc.model, pc.data, q)
    for name in (cfg.left_sole_body, cfg.right_sole_body):
        frame = pc.data.oMf[pc.model.getFrameId(name)]
        assert np.allclose(frame.translation, data.xpos[g1_model.body(name).id], atol=1e-9)


@pytest.mark.parametrize("sensing", ["ideal", "noisy"])
def test_g1_stands_two_seconds_without_mujoco_warnings(g1, sensing):
    """G1 stands from its sensors; the simulation's truth judges it.

    The plant stands ``settle_time`` under the controller before t = 0, so the
    robot is no longer exactly where it was placed: the soft sole contacts and
    the servos under the load let the CoM sag (≈ 0.1 mm measured), and with
    noisy sensors the controller holds the *estimated* CoM, which carries the
    biases of the encoders, the IMU and the localization (≈ 1 mm measured).
    """
    left = SoleReference(np.array([0.0, 0.1, 0.0]))
    right = SoleReference(np.array([0.0, -0.1, 0.0]))
    plant = FullBodyPlant(g1, left, right, sensing=sensing)
    com0, _ = plant.true_com()
    bias = STAND_BIAS if sensing == "noisy" else 0.0
    assert com0[2] == pytest.approx(g1.com_height, abs=STAND_SAG + bias)
    ref = WholeBodyReference(
        com=plant.measured_com()[0], com_velocity=np.zeros(3), left=left, right=right
    )
    sway = []
    for _ in range(200):
        plant.step(ref, 0.01)
        sway.append(np.linalg.norm(plant.true_com()[1][:2]))
    assert plant.time == pytest.approx(2.0)
    assert plant.mujoco_warnings == []
    assert plant.fall_reason() is None
    com, _ = plant.true_com()
    assert np.linalg.norm(com - com0) < 0.002
    assert math.sqrt(np.mean(np.square(sway))) < STAND_SWAY
    cl, cr = plant.contact_forces()
    assert cl.force[2] + cr.force[2] == pytest.approx(g1.mass * GRAVITY, rel=0.05)


def test_robot_toml_controller_table_sets_the_whole_body_gains(g1):
    from fapa.kinematics import WholeBodyGains, robot_gains

    gains = robot_gains(g1)
    assert gains.com_weight == g1.extra["controller"]["com_weight"] != WholeBodyGains().com_weight
    assert gains.swing_weight == WholeBodyGains().swing_weight  # not set: the default
    # G1's feed-forward acceleration is low-passed, Talos' is not (the default)
    assert gains.feedforward_smoothing == 0.025 != WholeBodyGains().feedforward_smoothing == 0.0
    assert robot_gains(load_robot("talos")).feedforward_smoothing == 0.0
    bad = replace(g1, extra={**g1.extra, "controller": {"com_wieght": 1.0}})
    with pytest.raises(InputError, match="unknown field.*com_wieght.*com_weight"):
        robot_gains(bad)


def test_the_moving_box_is_the_robots_own_and_the_papers_by_default(g1, tmp_path, monkeypatch):
    from fapa.mpc import MpcParams
    from fapa.robot import PAPER_ZMP_BOX

    assert MpcParams.for_robot(g1).box == g1.zmp_box == (0.07, 0.035, 0.035)
    for name in ("talos", "template"):  # no [gait] zmp_box: the paper's
        assert MpcParams.for_robot(load_robot(name)).box == PAPER_ZMP_BOX == MpcParams().box
    text = (g1.folder / "robot.toml").read_text()
    monkeypatch.setattr("fapa.robot.robots_dir", lambda: tmp_path)
    (tmp_path / "wide").mkdir()
    wide = text.replace("zmp_box = [0.07, 0.035, 0.035]", "zmp_box = [0.07, 0.06, 0.035]")
    (tmp_path / "wide" / "robot.toml").write_text(wide)
    with pytest.raises(RobotError, match=r"zmp_box: .* does not fit in the sole"):
        load_robot("wide")


def test_a_malformed_sole_links_table_is_rejected(g1):
    model = {**g1.extra["model"], "sole_links": {"left_parent": "x", "offset": [0.0, 0.0]}}
    with pytest.raises(RobotError, match="sole_links"):
        robot_model.model_config(replace(g1, extra={**g1.extra, "model": model}))
    model["sole_links"] = {"left_parent": "nope", "right_parent": "nope", "offset": [0, 0, 0]}
    with pytest.raises(RobotError, match="no link 'nope'"):
        mjcf.build_model(replace(g1, extra={**g1.extra, "model": model}))


def test_the_gait_bounds_are_the_intervals_of_the_min_and_max_entries(g1):
    # [gait.bounds] of robots/g1/robot.toml: dz_min = -0.02, dz_max = 0.10
    assert g1.bounds.dz == Interval(-0.02, 0.10)
    assert g1.bounds.dz.contains(-0.02) and not g1.bounds.dz.contains(-0.03)
    assert g1.bounds.dz.contains(-0.03, tol=0.015)
    assert g1.bounds.t_ss == GaitBounds().t_ss == Interval(0.5, 0.7)


def test_stairs_beyond_g1s_reach_are_refused_by_plan_validation(g1):
    # stairs-up-down steps down 0.05 m at 0.25 m steps: beyond G1's dz_min (its reach)
    assert g1.bounds.dz.low > -0.05
    with pytest.raises(PlanError, match=r"height change -0\.050 m outside"):
        load_scene("stairs-up-down").build(g1)
    load_scene("stairs-up-down").build(load_robot("talos"))  # within Talos' reach
    for name, _ in available_scenes():
        if name != "stairs-up-down":
            load_scene(name).build(g1)


# --------------------------------------------------------------------------- every full-body robot


@pytest.mark.parametrize("name", FULL_BODY)
def test_the_robot_walks_a_few_steps_on_empty_and_lands_on_the_plan(name):
    result = run(RunConfig(scene="empty", plant=name, duration=4.5), keep_ticks=True)
    s = result.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["robot"] == name
    assert s["mpc"]["infeasible"] == 0
    assert s["steps_taken"] >= 3
    assert_landed_on_plan(result, at_least=3)


@pytest.mark.parametrize("name", FULL_BODY)
def test_the_robot_walks_two_patches_up_the_step_to_the_end_and_lands_on_the_plan(name):
    """The whole of ``two-patches`` (noisy sensors, seed 0): the step up and the walk after it."""
    result = run(RunConfig(scene="two-patches", plant=name), keep_ticks=True)
    s = result.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["t_end"] == pytest.approx(result.plan.duration, abs=0.011)  # ran to the plan's end
    plan = result.plan
    up = [j for j in range(2, len(plan.steps)) if plan.steps[j].position[2] > 0.0]
    assert len(up) >= 2  # both feet step up
    assert s["steps_taken"] == s["steps_planned"]
    assert_landed_on_plan(result, at_least=len(plan.steps) - 2)


def test_the_swing_lift_is_the_robots_own_and_the_swing_modules_by_default(g1):
    from fapa.swing import LIFT_FRACTION

    assert g1.swing_lift == 0.0  # robots/g1/robot.toml [gait] swing_lift
    for name in ("talos", "template"):  # no [gait] swing_lift: the default
        assert load_robot(name).swing_lift == LIFT_FRACTION
