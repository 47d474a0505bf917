"""The full-body Talos stands, walks and is pushed in MuJoCo physics (free base, real contacts)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_landed_on_plan, landings

from fapa.errors import InputError
from fapa.kinematics import SoleReference, Support, WholeBodyReference
from fapa.robot import GRAVITY
from fapa.sim.fullbody import FullBodyPlant

WIDTH = 0.2  # distance between the sole centres [m]
LEFT = SoleReference(np.array([0.0, WIDTH / 2, 0.0]))
RIGHT = SoleReference(np.array([0.0, -WIDTH / 2, 0.0]))
DT = 0.01


def _stand_ref(plant: FullBodyPlant) -> WholeBodyReference:
    com, _ = plant.measured_com()
    return WholeBodyReference(com=com, com_velocity=np.zeros(3), left=LEFT, right=RIGHT)


class _Walk:
    """Hand-made walk: LIP CoM from a ZMP that moves between the feet in double
    support; quintic/cosine swing arcs. Steps alternate, starting with the right."""

    def __init__(self, com0, com_height, targets, t_ds=0.4, t_ss=0.7, t0=0.5, h=0.05):
        self.eta = math.sqrt(GRAVITY / com_height)
        self.t_ds, self.t_ss, self.t0, self.h = t_ds, t_ss, t0, h
        self.z = float(com0[2])
        feet = {"left": LEFT.position, "right": RIGHT.position}
        self.steps = []  # (swing side, from, to)
        for i, target in enumerate(targets):
            side = "right" if i % 2 == 0 else "left"
            self.steps.append((side, feet[side].copy(), np.asarray(target, float)))
            feet[side] = np.asarray(target, float)
        self.final = feet
        self.duration = t0 + len(targets) * (t_ds + t_ss) + t_ds + 1.0
        step = 0.001
        ts = np.arange(0.0, self.duration + step, step)
        zmp = np.array([self._zmp(t) for t in ts])
        lam = math.exp(-self.eta * step)
        xu = zmp.copy()
        for k in range(len(ts) - 2, -1, -1):
            xu[k] = lam * xu[k + 1] + (1 - lam) * zmp[k]
        xc = np.empty_like(zmp)
        xc[0] = np.asarray(com0, float)[:2]
        for k in range(len(ts) - 1):
            xc[k + 1] = xu[k] + (xc[k] - xu[k]) * lam
        self.step, self.xc, self.vc = step, xc, self.eta * (xu - xc)

    def _phase(self, t):
        """(index of the step, 'ds' | 'ss' | 'end', phase fraction)."""
        tt = t - self.t0
        if tt < 0:
            return -1, "ds", 0.0
        period = self.t_ds + self.t_ss
        i = int(tt // period)
        if i >= len(self.steps):
            n = len(self.steps)
            return n, "end", min(1.0, (tt - n * period) / self.t_ds)
        r = tt - i * period
        if r < self.t_ds:
            return i, "ds", r / self.t_ds
        return i, "ss", (r - self.t_ds) / self.t_ss

    def _zmp(self, t):
        i, phase, s = self._phase(t)
        mid0 = 0.5 * (LEFT.position + RIGHT.position)[:2]
        if i < 0:
            return mid0

        def stance_of(k):
            side = "left" if self.steps[k][0] == "right" else "right"
            for j in range(k - 1, -1, -1):
                if self.steps[j][0] == side:
                    return self.steps[j][2][:2]
            return (LEFT if side == "left" else RIGHT).position[:2]

        prev = mid0 if i == 0 else stance_of(i - 1)
        if phase == "end":
            end = 0.5 * (self.final["left"] + self.final["right"])[:2]
            return (1 - s) * stance_of(len(self.steps) - 1) + s * end
        cur = stance_of(i)
        return (1 - s) * prev + s * cur if phase == "ds" else cur

    def reference(self, t):
        k = min(round(t / self.step), len(self.xc) - 1)
        com = np.array([*self.xc[k], self.z])
        vel = np.array([*self.vc[k], 0.0])
        i, phase, s = self._phase(t)
        feet = {"left": LEFT, "right": RIGHT}
        for j, (side, _, to) in enumerate(self.steps):
            if j < i or (j == i and phase == "end"):
                feet[side] = SoleReference(to)
        support: Support = "double"
        if phase == "ss":
            side, p0, p1 = self.steps[i]
            sh = 10 * s**3 - 15 * s**4 + 6 * s**5
            dsh = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.t_ss
            pos = p0 + sh * (p1 - p0)
            vel_sw = dsh * (p1 - p0)
            pos[2] += self.h * 0.5 * (1 - math.cos(2 * math.pi * s))
            vel_sw[2] += self.h * math.pi * math.sin(2 * math.pi * s) / self.t_ss
            feet[side] = SoleReference(pos, 0.0, vel_sw)
            support = "left" if side == "right" else "right"
        return WholeBodyReference(com, vel, feet["left"], feet["right"], support)

    def landing_time(self, j):
        """Middle of the double support after step j lands [s]."""
        return self.t0 + (j + 1) * (self.t_ds + self.t_ss) + 0.5 * self.t_ds


@pytest.fixture(scope="module")
def stood(talos):
    plant = FullBodyPlant(talos, LEFT, RIGHT)
    ref = _stand_ref(plant)
    heights, coms = [], []
    for _ in range(round(2.0 / DT)):
        plant.step(ref, DT)
        heights.append(plant.base_pose()[0][2])
        coms.append(plant.measured_com()[0])
    return plant, np.array(heights), np.array(coms)


def test_it_stands_two_seconds_without_warnings(stood):
    plant, heights, _ = stood
    assert plant.time == pytest.approx(2.0)
    assert plant.mujoco_warnings == []
    assert plant.fall_reason() is None
    assert heights.max() - heights.min() < 0.01


def test_the_com_stays_between_the_feet(stood):
    _, _, coms = stood
    assert np.all(np.abs(coms[:, 1]) < 0.5 * WIDTH)
    assert np.all(np.abs(coms[:, 0]) < 0.02)


def test_the_soles_carry_the_weight(stood, talos):
    plant, _, _ = stood
    left, right = plant.contact_forces()
    assert left.points > 0 and right.points > 0
    assert left.force[2] + right.force[2] == pytest.approx(talos.mass * GRAVITY, rel=0.05)
    li, ri = plant.contact_impulse()
    assert (li + ri)[2] == pytest.approx(talos.mass * GRAVITY * DT, rel=0.05)
    assert abs(left.force[2] - right.force[2]) < 0.1 * talos.mass * GRAVITY
    # the tick's mean force is the impulse over the tick
    fl, fr = plant.tick_contact_forces()
    np.testing.assert_allclose(fl * DT, li, rtol=1e-12)
    np.testing.assert_allclose(fr * DT, ri, rtol=1e-12)


def test_body_poses_are_batched(stood):
    plant, _, _ = stood
    pos, quat = plant.body_poses()
    assert pos.shape == (plant.model.nbody, 3) and quat.shape == (plant.model.nbody, 4)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)


@pytest.fixture(scope="module")
def walked(talos):
    plant = FullBodyPlant(talos, LEFT, RIGHT)
    com0, _ = plant.measured_com()
    targets = [
        [0.15, -0.1, 0.0],
        [0.30, 0.1, 0.0],
        [0.45, -0.1, 0.0],
        [0.60, 0.1, 0.0],
        [0.60, -0.1, 0.0],
    ]
    walk = _Walk(com0, talos.com_height, targets, h=talos.swing_height)
    landings = []
    j = 0
    reason = None
    while plant.time < walk.duration - 1e-9:
        plant.step(walk.reference(plant.time), DT)
        reason = plant.fall_reason()
        if reason:
            break
        if j < len(targets) and plant.time >= walk.landing_time(j) - 1e-9:
            side = walk.steps[j][0]
            pose = plant.sole_poses()[0 if side == "left" else 1]
            landings.append((side, pose, np.asarray(targets[j])))
            j += 1
    return plant, landings, reason


def test_a_scripted_walk_does_not_fall(walked):
    plant, landings, reason = walked
    assert reason is None
    assert len(landings) == 5
    assert plant.mujoco_warnings == []


def test_every_foot_lands_on_its_target(walked):
    _, landings, _ = walked
    sides = [side for side, _, _ in landings]
    assert sides == ["right", "left", "right", "left", "right"]
    for _, pose, target in landings:
        assert np.linalg.norm(pose.position[:2] - target[:2]) < 0.02
        assert abs(pose.yaw) < 0.05
        assert pose.tilt < 0.05
        assert abs(pose.position[2] - target[2]) < 0.005


def test_the_walk_ends_with_the_com_between_the_feet(walked):
    plant, _, _ = walked
    com, vel = plant.measured_com()
    left, right = plant.sole_poses()
    mid = 0.5 * (left.position + right.position)
    assert np.linalg.norm(com[:2] - mid[:2]) < 0.03
    assert np.linalg.norm(vel) < 0.05


def _push(talos, force, duration, start=0.3):
    plant = FullBodyPlant(talos, LEFT, RIGHT)
    ref = _stand_ref(plant)
    plant.apply_push(force, start, duration)
    contact = np.zeros(3)
    v0 = v1 = np.zeros(3)
    while plant.time < start + duration + 0.5:
        t = plant.time
        if abs(t - start) < 1e-9:
            v0 = plant.true_com()[1]
        plant.step(ref, DT)
        if start - 1e-9 <= t < start + duration - 1e-9:
            li, ri = plant.contact_impulse()
            contact += li + ri
        if abs(plant.time - (start + duration)) < 1e-9:
            v1 = plant.true_com()[1]
    return plant, v1 - v0, contact


def test_a_push_delivers_its_impulse_and_the_momentum_balances(talos):
    force, duration = np.array([200.0, 0.0, 0.0]), 0.1
    plant, dv, contact = _push(talos, force, duration)
    ((push, delivered),) = plant.delivered_impulse()
    np.testing.assert_allclose(delivered, force * duration, atol=1e-9)
    np.testing.assert_allclose(push.impulse, force * duration)
    gravity = np.array([0.0, 0.0, -GRAVITY]) * plant.mass * duration
    np.testing.assert_allclose(plant.mass * dv, delivered + contact + gravity, atol=0.05)
    # the stiff stance sends part of the push into the ground through the feet
    assert 0.4 < dv[0] * plant.mass / delivered[0] < 1.0
    assert plant.fall_reason() is None


def test_a_short_push_changes_the_com_velocity_mostly_by_impulse_over_mass(talos):
    force, duration = np.array([0.0, -1000.0, 0.0]), 0.02
    plant, dv, contact = _push(talos, force, duration)
    expected = force * duration / plant.mass
    # the soles' friction takes a part of even a short push; the rest moves the CoM
    gravity = np.array([0.0, 0.0, -GRAVITY]) * plant.mass * duration
    np.testing.assert_allclose(plant.mass * dv, force * duration + contact + gravity, atol=0.05)
    assert 0.7 * expected[1] > dv[1] > expected[1]
    assert plant.fall_reason() is None


def test_a_strong_push_is_reported_as_a_fall(talos):
    plant = FullBodyPlant(talos, LEFT, RIGHT)
    ref = _stand_ref(plant)
    plant.apply_push([900.0, 0.0, 0.0], 0.1, 0.2)
    reason = None
    while plant.time < 3.0 and reason is None:
        plant.step(ref, DT)
        reason = plant.fall_reason()
    assert reason is not None
    assert "touched the terrain" in reason or "base" in reason


def test_bad_pushes_and_periods_are_rejected(stood):
    plant, _, _ = stood
    with pytest.raises(InputError, match="duration"):
        plant.apply_push([1.0, 0.0, 0.0], plant.time + 1.0, 0.0)
    with pytest.raises(InputError, match="before"):
        plant.apply_push([1.0, 0.0, 0.0], plant.time - 1.0, 0.1)
    with pytest.raises(InputError, match="3 finite"):
        plant.apply_push([1.0, 0.0], plant.time + 1.0, 0.1)
    with pytest.raises(InputError, match="multiple"):
        plant.step(_stand_ref(plant), 0.0105)


# --------------------------------------------------------------------------- closed loop
# The whole stack (IS-MPC, swing, whole-body IK, MuJoCo) through fapa.run.


@pytest.fixture(scope="module")
def walked_on_empty():
    from fapa.run import RunConfig, run

    return run(RunConfig(scene="empty", plant="talos", duration=4.5), keep_ticks=True)


@pytest.fixture(scope="module")
def stepped_up():
    from fapa.run import RunConfig, run

    return run(RunConfig(scene="two-patches", plant="talos", duration=5.5), keep_ticks=True)


def test_the_closed_loop_walks_three_steps_with_every_mpc_tick_feasible(walked_on_empty):
    s = walked_on_empty.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    assert s["steps_taken"] >= 3


def test_closed_loop_feet_land_on_the_plan(walked_on_empty):
    assert_landed_on_plan(walked_on_empty, at_least=3)


def test_the_estimated_com_follows_the_reference_and_the_margins_stay_open(walked_on_empty):
    err = np.array([np.linalg.norm(t.com - t.com_reference) for t in walked_on_empty.ticks])
    assert err.max() < 0.005
    margins = np.array([t.margins for t in walked_on_empty.ticks])
    # the template keeps ≈ 0.010 m on this plan; IS-MPC on the noisy estimate (capture
    # point ≈ 4 mm p95 from the truth) keeps less, but never closes the region
    assert margins.min() > 0.003


def test_every_tick_records_the_estimate_against_the_truth(walked_on_empty):
    res = walked_on_empty
    errors = [t.estimation_error for t in res.ticks]
    assert all(set(e) == {"com", "com_velocity", "capture_point"} for e in errors)
    cp = np.array([e["capture_point"] for e in errors])
    # the same scores as the summary's (which they are the per-tick values of)
    assert np.percentile(cp, 95) == pytest.approx(
        res.summary["estimation"]["capture_point_m"]["p95"], abs=1e-6
    )
    assert 0.0 < cp.max() < 0.02


def test_it_steps_up_onto_the_platform_and_lands_on_the_plan(stepped_up):
    s = stepped_up.summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    plan = stepped_up.plan
    up = next(j for j in range(2, len(plan.steps)) if plan.steps[j].position[2] > 0.0)
    landed = landings(stepped_up)
    assert len(landed) > up - 2  # the first footstep up has landed
    assert_landed_on_plan(stepped_up, at_least=up - 1)


def test_a_moderate_push_is_recovered_and_reported(talos):
    from fapa.run import RunConfig, run
    from fapa.sim.push import make_push

    push = make_push(2.7, 3.0, (0.0, 1.0, 0.0), 0.01)  # mid single support, 3 m/s² × 10 ms
    s = run(RunConfig(scene="empty", plant="talos", duration=4.0, pushes=(push,))).summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    (report,) = s["pushes"]
    assert report["applied"]
    assert report["force_N"] == pytest.approx(talos.mass * 3.0, rel=1e-3)
    assert report["impulse_Ns"] == pytest.approx(talos.mass * 3.0 * 0.01, rel=1e-3)
    assert report["dv_expected_mps"] == pytest.approx(0.03)
    # from the sensors, over the push and the 0.2 s after it: A·duration within the
    # noise of 21 ticks of unexplained velocity change (≈ ±0.015 m/s)
    assert abs(report["dv_estimated_along_mps"] - 0.03) < 0.015


def test_the_papers_push_is_survived_on_talos_with_f_fapa_and_without_it_talos_falls(talos):
    from fapa.run import RunConfig, run
    from fapa.sim.push import make_push

    push = make_push(4.5, 15.6, (-2.0, -1.0, 0.0), 0.01)  # ≈ 14 N·s on 90 kg
    plain = run(RunConfig(scene="empty", plant="talos", duration=7.0, pushes=(push,))).summary
    # the MPC goes infeasible, carries on with its least-violation solution, and
    # the physics ends the run
    assert plain["outcome"] == "fell", plain["reason"]
    assert plain["mpc"]["infeasible"] > 0
    assert plain["mpc"]["first_infeasible_s"] < float(plain["t_end"])
    s = run(
        RunConfig(scene="empty", plant="talos", adapt="f-fapa", duration=7.0, pushes=(push,))
    ).summary
    assert s["outcome"] == "completed", s["reason"]
    assert s["mpc"]["infeasible"] == 0
    assert s["fapa"]["adaptations"] >= 1
    (report,) = s["pushes"]
    assert report["impulse_Ns"] == pytest.approx(talos.mass * 0.156, rel=1e-3)
    assert 0.85 * 0.156 < report["dv_estimated_along_mps"] < 1.15 * 0.156


def test_the_estimator_attributes_a_push_to_external_forces(talos):
    from fapa.scene import load_scene
    from fapa.sim.fullbody_run import FullBodyRunPlant
    from fapa.sim.push import make_push
    from fapa.stabilizer import stabilizer_gains
    from fapa.walk import PUSH_WINDOW

    scene = load_scene("empty")
    _, plan = scene.build(talos)
    push = make_push(0.3, 2.0, (1.0, 0.0, 0.0), 0.05)
    plant = FullBodyRunPlant(talos, scene.blocks, plan, (push,))
    ref = _stand_ref(plant.plant)
    measured = np.zeros(3)
    quiet = 0.0
    while plant.plant.time < 0.6 - 1e-9:
        t = plant.plant.time
        plant.plant.step(ref, DT)
        dv = plant.pushed_velocity()
        if 0.3 - 1e-9 <= t < 0.35 + PUSH_WINDOW - 1e-9:  # as runs report it
            measured += dv
        else:
            quiet = max(quiet, float(np.linalg.norm(dv[:2])))  # as the stabilizer tests it
    # from the sensors only: most of the push's 0.1 m/s along x, little across, and
    # standing still alone stays below the push-detection threshold
    # (25 ticks summed: each carries a few mm/s of noise, ≈ 0.015 m/s over the window)
    assert 0.07 < measured[0] < 0.13
    assert abs(measured[1]) < 0.03
    assert quiet < stabilizer_gains(talos.extra, talos.name).push_threshold


# --------------------------------------------------------------------------- servo gains, feed-forward


@pytest.fixture(scope="module")
def fresh(talos):
    return FullBodyPlant(talos, LEFT, RIGHT)


def test_the_swinging_leg_gets_its_swing_gains_without_a_torque_jump(fresh):
    plant = fresh
    plant.step(_stand_ref(plant), DT)
    stance = plant.servo_gains()
    q = plant.readings.q  # the switch is bumpless on what the controller measures
    torque_before = stance[:, 0] * (plant.q_desired[plant._act_q] - q)
    ref = _stand_ref(plant)
    swing_ref = WholeBodyReference(ref.com, ref.com_velocity, ref.left, ref.right, "left")
    plant._schedule_servos(swing_ref.support, plant.readings.q)
    gains = plant.servo_gains()
    torque_after = gains[:, 0] * (plant.q_desired[plant._act_q] - q)
    np.testing.assert_allclose(torque_after, torque_before, atol=1e-9)
    right, left = plant._leg["right"], plant._leg["left"]
    assert right.sum() == 6 and left.sum() == 6
    assert np.all(gains[right, 0] < stance[right, 0])
    np.testing.assert_allclose(gains[~right], stance[~right])
    plant._schedule_servos("double", plant.readings.q)
    np.testing.assert_allclose(plant.servo_gains(), stance)


def test_the_feedforward_carries_the_load_so_the_leg_servos_barely_deflect(talos):
    deflections = {}
    for ff in (True, False):
        from fapa.sim.fullbody import PlantOptions

        # ideal sensors: with noisy ones the servos also hold the encoder biases
        # (kp × 5e-4 rad ≈ 10 N m), which says nothing of the feed-forward model
        plant = FullBodyPlant(
            talos, LEFT, RIGHT, options=PlantOptions(feedforward=ff), sensing="ideal"
        )
        ref = _stand_ref(plant)
        for _ in range(50):
            plant.step(ref, DT)
        legs = plant._leg["left"] | plant._leg["right"]
        dq = plant.q_desired[plant._act_q] - plant.data.qpos[plant._act_q]
        deflections[ff] = float(np.abs(dq[legs]).max())
        if ff:
            # the servo torque left is a small correction of the feed-forward
            tau = plant.data.actuator_force[legs]
            assert np.abs(tau - plant.feedforward.last[legs]).max() < 0.1 * np.abs(tau).max()
    assert deflections[True] < 0.2 * deflections[False]


def test_the_feedforward_acceleration_is_low_passed_when_asked(fresh):
    from fapa.feedforward import InverseDynamics

    ref, q = _stand_ref(fresh), fresh.estimate.qpos
    bodies = (fresh.controller.config.left_sole_body, fresh.controller.config.right_sole_body)
    v = np.zeros(fresh.model.nv)
    v[fresh._act_v[:12]] = 0.05  # a step in the legs' desired velocity

    def second_tick(smoothing: float, first: np.ndarray) -> np.ndarray:
        ff = InverseDynamics(fresh.model, fresh.pinocchio, bodies, smoothing)
        ff.torques(ref, q, first, DT)
        return ff.torques(ref, q, v, DT).copy()

    steady = second_tick(0.0, v)  # no acceleration
    raw = second_tick(0.0, np.zeros_like(v)) - steady
    smooth = second_tick(0.025, np.zeros_like(v)) - steady
    assert np.abs(raw).max() > 1.0  # the step asks for a one-tick torque
    # within the force range τ is affine in the acceleration: the low-passed step
    # is dt / (τ_a + dt) of it
    np.testing.assert_allclose(smooth, DT / (0.025 + DT) * raw, atol=1e-6)
    with pytest.raises(InputError, match="smoothing"):
        InverseDynamics(fresh.model, fresh.pinocchio, bodies, -0.01)


def test_the_feedforward_stays_within_the_actuators_force_range(fresh):
    from fapa.feedforward import InverseDynamics

    ref, q = _stand_ref(fresh), fresh.estimate.qpos
    bodies = (fresh.controller.config.left_sole_body, fresh.controller.config.right_sole_body)
    ff = InverseDynamics(fresh.model, fresh.pinocchio, bodies)
    v = np.zeros(fresh.model.nv)
    ff.torques(ref, q, v, DT)
    v[fresh._act_v[:12]] = 2.0  # the legs' desired velocity jumps by 2 rad/s in a tick
    tau = ff.torques(ref, q, v, DT)
    m = fresh.model
    limited = m.actuator_forcelimited.astype(bool)
    lo, hi = m.actuator_forcerange[:, 0], m.actuator_forcerange[:, 1]
    assert limited[:12].all()
    assert np.all(tau[limited] >= lo[limited]) and np.all(tau[limited] <= hi[limited])
    # the jump asks for more than the legs' actuators give: those are held at their limit
    at_limit = np.isclose(tau, lo) | np.isclose(tau, hi)
    assert at_limit[:12].sum() >= 2
    np.testing.assert_array_equal(ff.last, tau)


def test_the_load_split_follows_the_zmp_between_the_soles(fresh):
    ref = _stand_ref(fresh)
    left_zmp = WholeBodyReference(
        ref.com, ref.com_velocity, ref.left, ref.right, "double", zmp=LEFT.position
    )
    assert fresh.feedforward.load_split(left_zmp) == pytest.approx((1.0, 0.0))
    mid = WholeBodyReference(ref.com, ref.com_velocity, ref.left, ref.right, zmp=np.zeros(3))
    assert fresh.feedforward.load_split(mid) == pytest.approx((0.5, 0.5))
    single = WholeBodyReference(ref.com, ref.com_velocity, ref.left, ref.right, "right")
    assert fresh.feedforward.load_split(single) == (0.0, 1.0)


# --------------------------------------------------------------------------- swing clearance
