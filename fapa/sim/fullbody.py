"""Full-body plant: the robot in MuJoCo physics, controlled from its own sensors.

Every control tick (:meth:`FullBodyPlant.step`):

1. control, from the sensor readings and the state estimate only
   (:meth:`FullBodyPlant.control`): the swinging leg gets its swing servo
   gains (bumpless on the encoders), the whole-body IK solves q̇* at the
   estimated configuration, the inverse dynamics of the desired motion with
   the load on the supporting soles gives feed-forward torques τ_ff, and the
   servo targets start from the last desired joints held near the encoders;
2. physics (:meth:`FullBodyPlant._actuate`): ``mj_step`` for the control
   period, each servo getting ``kp (q_d − q) + kv (q̇* − q̇) + τ_ff`` with q_d
   moving along q̇* (one MuJoCo position actuator per joint, the total clamped
   to the joint's effort); scheduled pushes act on the base through
   ``xfrc_applied`` for exactly the sub-steps in their window; the sensors
   are sampled after every sub-step;
3. sensing and estimation: :class:`fapa.sim.sensors.SensorSuite` readings
   (noise, bias, latency) go to :class:`fapa.estimation.estimator.StateEstimator`.

The base is free (a MuJoCo free joint): the robot stands on its soles through
real contacts only. Before the run's t = 0 it stands for ``settle_time`` under
the controller. The simulation's state is read only by the physics and by the
truth accessors (:meth:`FullBodyPlant.true_com`, sole poses, contact forces,
falls) that judge and score, never by :meth:`FullBodyPlant.control`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

from fapa import robot_model
from fapa.errors import InputError, SolverError
from fapa.estimation.estimator import StateEstimator, estimator_params
from fapa.estimation.kinematics import RobotKinematics
from fapa.feedforward import InverseDynamics
from fapa.force_difference import ForceDifference, ForceDifferenceGains
from fapa.kinematics import (
    SoleReference,
    WholeBodyController,
    WholeBodyGains,
    WholeBodyReference,
    WholeBodySolution,
    chain_joints,
    yaw_of,
)
from fapa.robot import RobotParams
from fapa.sim import mjcf
from fapa.sim.sensors import FT_SITES, Sensing, SensorSuite, sensing_params
from fapa.stabilizer import stabilizer_gains
from fapa.world import Block

log = logging.getLogger(__name__)

_DIVERGENCE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


class PoseLike(Protocol):
    """Anything with a ``position`` (3,) [m] and a ``yaw`` [rad]."""

    @property
    def position(self) -> np.ndarray: ...
    @property
    def yaw(self) -> float: ...


@dataclass(frozen=True)
class SolePose:
    """Measured pose of a sole (centre of its rectangle, on its bottom face).

    Attributes:
        position: world position [m], (3,).
        yaw: heading of the sole x axis [rad].
        rotation: world rotation matrix (3, 3).
        tilt: angle between the sole normal and the vertical [rad].
    """

    position: np.ndarray
    yaw: float
    rotation: np.ndarray
    tilt: float


@dataclass(frozen=True)
class SoleContact:
    """Contact force of the terrain on one sole, summed over its contact points.

    Attributes:
        force: total force in the world frame [N], (3,).
        normal: sum of the normal components [N].
        points: number of contact points.
    """

    force: np.ndarray
    normal: float
    points: int


@dataclass(frozen=True)
class ForcePush:
    """A force on the base body held for a duration.

    Attributes:
        force: force in the world frame [N], (3,).
        start: start time [s].
        duration: duration [s].
    """

    force: np.ndarray
    start: float
    duration: float

    @property
    def impulse(self) -> np.ndarray:
        """Nominal impulse force × duration [N s], (3,)."""
        return self.force * self.duration


@dataclass
class _PushState:
    push: ForcePush
    delivered: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class ServoTargets:
    """What the controller sends the joint servos for one tick (actuator order).

    Attributes:
        start: desired joint positions at the start of the tick [rad].
        velocity: desired joint velocities q̇* [rad/s]; the targets move along them.
        offset: target offset carrying the damping and feed-forward terms [rad]
            (kv q̇* / kp + τ_ff / kp).
    """

    start: np.ndarray
    velocity: np.ndarray
    offset: np.ndarray


@dataclass(frozen=True)
class PlantTiming:
    """Wall time spent by the plant since its creation.

    Attributes:
        ticks: control ticks run.
        ik: total time in the whole-body IK [s].
        physics: total time in ``mj_step`` and the servo updates [s].
        measurement: total time in the post-step kinematics [s].
        simulated: simulated time [s].
    """

    ticks: int
    ik: float
    physics: float
    measurement: float
    simulated: float

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time [-]."""
        wall = self.ik + self.physics + self.measurement
        return self.simulated / wall if wall > 0 else math.inf


@dataclass(frozen=True)
class PlantOptions:
    """Options of the full-body plant.

    Attributes:
        fall_height: the base below this share of its initial height above the soles
            is a fall [-] (Talos: 0.6 × 0.99 m; G1: 0.6 × 0.69 m).
        fall_tilt: the base tilted more than this from upright is a fall [rad].
        max_tracking_error: bound of |q_d − q| of the servo targets [rad] (anti wind-up).
        settle_time: physics time run with the initial targets after placing the robot [s].
        feedforward: add the inverse-dynamics torques of the desired motion to the
            servos (:class:`fapa.feedforward.InverseDynamics`).
    """

    max_tracking_error: float = 0.3
    fall_height: float = 0.6
    fall_tilt: float = 0.8
    settle_time: float = 0.3
    feedforward: bool = True


class FullBodyPlant:
    """The robot in MuJoCo, driven by the whole-body controller.

    Args:
        robot: a full-body robot (``load_robot("talos")``).
        left_sole: initial left sole pose in the world (``position`` [m], ``yaw`` [rad]);
            ``position[2]`` is the height of the terrain under it.
        right_sole: initial right sole pose.
        blocks: terrain blocks (objects with ``x, y, lx, ly, z`` and ``yaw``).
        ground: add a ground plane at z = 0.
        gains: whole-body controller gains.
        options: fall thresholds and servo options.

    Raises:
        RobotError: not a full-body robot.
        SolverError: no initial configuration puts the soles at the given poses.
    """

    def __init__(
        self,
        robot: RobotParams,
        left_sole: PoseLike,
        right_sole: PoseLike,
        blocks: Iterable[Block] = (),
        ground: bool = True,
        gains: WholeBodyGains | None = None,
        options: PlantOptions | None = None,
        sensing: Sensing = "noisy",
        seed: int = 0,
    ) -> None:
        self.robot = robot
        self.options = options if options is not None else PlantOptions()
        self.model = mjcf.build_model(robot, list(blocks), ground)
        self.data = mujoco.MjData(self.model)
        params = sensing_params(robot.extra, robot.name)
        self.sensors = SensorSuite(
            self.model, params if sensing == "noisy" else params.ideal(), 0.01, seed
        )
        self.controller = WholeBodyController(self.model, robot, gains)
        self.pinocchio = self.controller.pinocchio
        self._index_model()
        self._setup_servo_schedule()
        cfg = self.controller.config
        self.feedforward = InverseDynamics(
            self.model,
            self.pinocchio,
            (cfg.left_sole_body, cfg.right_sole_body),
            self.controller.gains.feedforward_smoothing,
        )
        self.force_difference = ForceDifference(
            ForceDifferenceGains.of(stabilizer_gains(robot.extra, robot.name))
        )
        """The stance soles' height difference (foot force difference control)."""
        self._pushes: list[_PushState] = []
        self._warnings_seen = self.data.warning.number.copy()
        self.mujoco_warnings: list[str] = []
        """MuJoCo warnings raised during the simulation (messages)."""
        self._ik_time = 0.0
        self._physics_time = 0.0
        self._meas_time = 0.0
        self._ticks = 0
        self.last_solution: WholeBodySolution | None = None
        self._place(_sole_ref(left_sole), _sole_ref(right_sole))

    def _index_model(self) -> None:
        """Ids and addresses of the model the plant reads and writes."""
        model = self.model
        self._left_geom = model.geom(mjcf.LEFT_SOLE_GEOM).id
        self._right_geom = model.geom(mjcf.RIGHT_SOLE_GEOM).id
        self._left_site = model.site(robot_model.LEFT_SOLE_SITE).id
        self._right_site = model.site(robot_model.RIGHT_SOLE_SITE).id
        self._base = model.body(self.controller.config.base_body).id
        self._terrain = model.geom_bodyid == 0
        # robot geoms other than the soles: their touching the terrain is a fall
        self._foreign = ~self._terrain
        self._foreign[[self._left_geom, self._right_geom]] = False
        self._sole_index = {self._left_geom: 0, self._right_geom: 1}
        self._f6 = np.zeros(6)
        self._cfrc_sum = np.zeros((model.nbody, 6))
        self._sub_steps = 0
        self._sole_bodies = model.geom_bodyid[[self._left_geom, self._right_geom]]
        self._act_q = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        free = int(np.nonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0][0])
        self._free_q = slice(int(model.jnt_qposadr[free]), int(model.jnt_qposadr[free]) + 7)
        self._act_v = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        kp = model.actuator_gainprm[:, 0]
        self._kp = kp.copy()
        self._kv_over_kp = -model.actuator_biasprm[:, 2] / kp

    def _place(self, left: SoleReference, right: SoleReference) -> None:
        """Put the robot on its soles, start sensing and estimation, stand until t = 0."""
        model, robot = self.model, self.robot
        qpos = self.controller.initial_configuration(left, right, robot.com_height)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0
        self.q_desired = qpos.copy()
        """Desired configuration (nq): the IK state; its joints are the servo targets."""
        self.qdot_desired = np.zeros(model.nv)
        """Desired velocity q̇* of the last tick (nv)."""
        self.data.ctrl[:] = qpos[self._act_q]
        base0 = qpos[self._free_q][2] - min(left.position[2], right.position[2])
        self._stand_height = float(base0)
        """Initial height of the base above the lower sole [m]."""
        # the robot stands for settle_time before the run's t = 0
        self.data.time = -round(self.options.settle_time / 0.01) * 0.01
        mujoco.mj_forward(model, self.data)
        self.sensors.sample(self.data)
        kinematics = RobotKinematics(
            model, (robot_model.LEFT_SOLE_SITE, robot_model.RIGHT_SOLE_SITE), FT_SITES
        )
        self.estimator = StateEstimator(
            kinematics,
            self.mass,
            estimator_params(robot.extra, robot.name),
            0.01,
            (robot.foot_length, robot.foot_width),
            encoder_latency=self.sensors.params.encoder_position.latency,
        )
        self.readings = self.sensors.read(self.time)
        """The sensor readings of the last tick (all the controller sees)."""
        self.estimate = self.estimator.update(self.readings)
        """The state estimate of the last tick."""
        com0 = self.true_com()[0]  # where the robot was placed: the standing reference
        stand = WholeBodyReference(
            com=com0, com_velocity=np.zeros(3), left=left, right=right, support="double"
        )
        for _ in range(round(self.options.settle_time / 0.01)):
            # standing still under the controller until the contacts settle
            self.step(stand, 0.01)
        self.data.time = round(self.data.time, 9)
        self._start_time = self.time

    # -- state ---------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return self.pinocchio.mass

    def true_com(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulation's CoM position [m] and velocity [m/s] (truth: for scoring only)."""
        model, data = self.model, self.data
        mujoco.mj_comVel(model, data)  # after the positions of _after_physics
        mujoco.mj_subtreeVel(model, data)
        return data.subtree_com[self._base].copy(), data.subtree_linvel[self._base].copy()

    def measured_com(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimated CoM position [m] and velocity [m/s] (from the sensors)."""
        return self.estimate.com.copy(), self.estimate.com_velocity.copy()

    def sole_poses(self) -> tuple[SolePose, SolePose]:
        """Measured (left, right) sole poses."""
        return self._sole(self._left_site), self._sole(self._right_site)

    def _sole(self, site: int) -> SolePose:
        rot = self.data.site_xmat[site].reshape(3, 3).copy()
        tilt = math.acos(max(-1.0, min(1.0, float(rot[2, 2]))))
        return SolePose(self.data.site_xpos[site].copy(), yaw_of(rot), rot, tilt)

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Base position [m] and quaternion (w, x, y, z)."""
        return self.data.xpos[self._base].copy(), self.data.xquat[self._base].copy()

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (nbody, 3) [m] and quaternions (nbody, 4) (w, x, y, z) of all bodies."""
        return self.data.xpos.copy(), self.data.xquat.copy()

    def _sole_forces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World forces (2, 3) [N], normal sums (2,) [N] and contact counts (2,) on the soles."""
        model, data = self.model, self.data
        forces = np.zeros((2, 3))
        normals = np.zeros(2)
        points = np.zeros(2, dtype=int)
        ncon = data.ncon
        if ncon == 0:
            return forces, normals, points
        geoms = data.contact.geom[:ncon]
        frames = data.contact.frame[:ncon]
        f6 = self._f6
        for i in range(ncon):
            g1, g2 = int(geoms[i, 0]), int(geoms[i, 1])
            side = self._sole_index.get(g2, -1)
            sign = 1.0
            if side < 0 or not self._terrain[g1]:
                side = self._sole_index.get(g1, -1)
                sign = -1.0
                if side < 0 or not self._terrain[g2]:
                    continue
            mujoco.mj_contactForce(model, data, i, f6)
            forces[side] += sign * (frames[i].reshape(3, 3).T @ f6[:3])
            normals[side] += f6[0]
            points[side] += 1
        return forces, normals, points

    def contact_forces(self) -> tuple[SoleContact, SoleContact]:
        """Terrain forces on the (left, right) sole during the last physics step, world frame."""
        forces, normals, points = self._sole_forces()
        return (
            SoleContact(forces[0], float(normals[0]), int(points[0])),
            SoleContact(forces[1], float(normals[1]), int(points[1])),
        )

    def contact_impulse(self) -> tuple[np.ndarray, np.ndarray]:
        """Contact impulse on the (left, right) sole over the last control tick [N s], world.

        Summed over the physics sub-steps (all contacts of the sole bodies: the
        terrain, and the other foot if they touch); divided by the control
        period it is the mean contact force of the tick.
        """
        left, right = self.timestep * self._cfrc_sum[self._sole_bodies, 3:]
        return left, right

    def tick_contact_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean contact force on the (left, right) sole over the last control tick [N], world.

        :meth:`contact_impulse` divided by the tick's duration.
        """
        left, right = self._cfrc_sum[self._sole_bodies, 3:] / max(self._sub_steps, 1)
        return left, right

    def terrain_contacts(self) -> list[str]:
        """Names of the bodies, other than the soles, touching the terrain."""
        model, data = self.model, self.data
        pairs = data.contact.geom[: data.ncon]
        terrain, foreign = self._terrain[pairs], self._foreign[pairs]
        # per contact: the robot geom other than a sole that touches the terrain (−1: none)
        other = np.where(
            terrain[:, 0] & foreign[:, 1],
            pairs[:, 1],
            np.where(terrain[:, 1] & foreign[:, 0], pairs[:, 0], -1),
        )
        bodies = dict.fromkeys(int(model.geom_bodyid[g]) for g in other if g >= 0)
        return [str(model.body(b).name) for b in bodies]

    def fall_reason(self) -> str | None:
        """Why the robot is considered fallen, or None while it stands/walks."""
        if not np.all(np.isfinite(self.data.qpos)):
            return "the simulation state is not finite"
        touching = self.terrain_contacts()
        if touching:
            return f"{', '.join(touching)} touched the terrain"
        base, quat = self.base_pose()
        height = base[2] - self.data.site_xpos[[self._left_site, self._right_site], 2].min()
        bound = self.options.fall_height * self._stand_height
        if height < bound:
            return f"the base is {height:.2f} m above the lowest sole (below {bound:.2f} m)"

        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        tilt = math.acos(max(-1.0, min(1.0, rot[8])))
        if tilt > self.options.fall_tilt:
            return f"the base is tilted {math.degrees(tilt):.0f} deg from upright"
        return None

    def timing(self) -> PlantTiming:
        """Wall time spent so far."""
        return PlantTiming(
            self._ticks,
            self._ik_time,
            self._physics_time,
            self._meas_time,
            self.time - self._start_time,
        )

    # -- pushes --------------------------------------------------------------------

    def apply_push(self, force: Sequence[float], start: float, duration: float) -> ForcePush:
        """Schedule a force on the base body (at its CoM) for ``duration`` from ``start``.

        The force acts on the physics sub-steps whose midpoint lies in
        [start, start + duration); :meth:`delivered_impulse` tells what was applied.

        Args:
            force: world-frame force [N], (3,).
            start: start time [s], not in the past.
            duration: duration [s], > 0.

        Raises:
            InputError: a malformed force, a non-positive duration or a start in the past.
        """
        f = np.asarray(force, dtype=float).reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise InputError(f"push force must be 3 finite numbers [N], got {force!r}")
        if not duration > 0:
            raise InputError(f"push duration must be > 0 [s], got {duration}")
        if start < self.time - 1e-12:
            raise InputError(f"push start {start} s is before the current time {self.time} s")
        push = ForcePush(f, float(start), float(duration))
        self._pushes.append(_PushState(push))
        return push

    def clear_pushes(self) -> None:
        """Forget every push scheduled by :meth:`apply_push`."""
        self._pushes = []

    def delivered_impulse(self) -> list[tuple[ForcePush, np.ndarray]]:
        """Each scheduled push with the impulse actually applied so far [N s]."""
        return [(s.push, s.delivered.copy()) for s in self._pushes]

    def _push_force(self, t: float, dt: float) -> np.ndarray:
        total = np.zeros(3)
        mid = t + 0.5 * dt
        for state in self._pushes:
            p = state.push
            if p.start <= mid < p.start + p.duration:
                total += p.force
                state.delivered += p.force * dt
        return total

    # -- stepping ------------------------------------------------------------------

    def step(self, ref: WholeBodyReference, dt_control: float = 0.01) -> WholeBodySolution:
        """Run one control tick: control on the estimate, physics, then sensing and estimation.

        Args:
            ref: whole-body reference of this tick.
            dt_control: control period [s], a multiple of the physics step.

        Raises:
            InputError: a control period that is not a positive multiple of the physics step.
            SolverError: the IK failed, or MuJoCo found the state diverging (it would
                reset the simulation).
        """
        h = self.model.opt.timestep
        n_sub = round(dt_control / h)
        if n_sub < 1 or abs(n_sub * h - dt_control) > 1e-9:
            raise InputError(
                f"control period {dt_control} s is not a positive multiple of the physics "
                f"step {h} s"
            )
        t0 = time.perf_counter()
        targets, sol = self.control(ref, dt_control)
        t1 = time.perf_counter()
        self._actuate(targets, n_sub)
        t2 = time.perf_counter()
        self._after_physics()
        self.readings = self.sensors.read(self.time)
        self.estimate = self.estimator.update(self.readings)
        t3 = time.perf_counter()
        self._ik_time += t1 - t0
        self._physics_time += t2 - t1
        self._meas_time += t3 - t2
        self._ticks += 1
        self.last_solution = sol
        return sol

    def control(
        self, ref: WholeBodyReference, dt_control: float
    ) -> tuple[ServoTargets, WholeBodySolution]:
        """The servo targets of one tick, from the sensor readings and the estimate only.

        The whole-body IK at the estimated configuration gives q̇*; the
        inverse-dynamics feed-forward is evaluated there too; the servo
        targets start from the last desired joints, held within
        ``max_tracking_error`` of the encoders (anti wind-up).
        """
        est, enc = self.estimate, self.readings.q
        self._schedule_servos(ref.support, enc)
        share = self.feedforward.load_split(ref)[0]
        ref = self.force_difference.update(ref, self.readings.wrenches[:, 2], share, dt_control)
        sol = self.controller.solve(est.qpos, ref, dt_control)
        qdot = sol.velocity
        self.qdot_desired = qdot
        joints_qdot = qdot[self._act_v]
        ff = self._kv_over_kp * joints_qdot
        if self.options.feedforward:
            # a position servo adds τ_ff when its target is shifted by τ_ff / kp
            ff = ff + self.feedforward.torques(ref, est.qpos, qdot, dt_control) / self._kp
        bound = self.options.max_tracking_error
        # np.clip's values, without its wrapping
        q_start = np.minimum(np.maximum(self.q_desired[self._act_q], enc - bound), enc + bound)
        self.q_desired[self._act_q] = q_start + dt_control * joints_qdot
        return ServoTargets(q_start, joints_qdot, ff), sol

    def _actuate(self, targets: ServoTargets, n_sub: int) -> None:
        """Physics for ``n_sub`` steps, the targets moving along q̇*; pushes act on the base."""
        model, data = self.model, self.data
        h = model.opt.timestep
        cfrc = self._cfrc_sum
        cfrc[:] = 0.0
        self._sub_steps = n_sub
        t0 = float(data.time)
        t_end = t0 + n_sub * h  # data.time restarts when MuJoCo resets the state
        # a push acts on a sub-step whose midpoint lies in its window (_push_force)
        pushing = any(
            s.push.start < t_end and t0 < s.push.start + s.push.duration for s in self._pushes
        )
        # the servo targets of every sub-step: start + ((i + 1) h) velocity + offset
        ctrls = targets.velocity[None, :] * (h * np.arange(1, n_sub + 1))[:, None]
        np.add(targets.start, ctrls, out=ctrls)
        np.add(ctrls, targets.offset, out=ctrls)
        ctrl = data.ctrl
        for i in range(n_sub):
            ctrl[:] = ctrls[i]
            if pushing:
                data.xfrc_applied[self._base, :3] = self._push_force(float(data.time), h)
            mujoco.mj_step(model, data)
            self.sensors.sample(data)
            # the force/torque sensors make mj_step compute cfrc_ext: the contact
            # forces that acted over this step
            np.add(cfrc, data.cfrc_ext, out=cfrc)
        self._check_warnings(t_end)
        data.xfrc_applied[self._base, :3] = 0.0

    # -- servo gains by support ------------------------------------------------------

    def _setup_servo_schedule(self) -> None:
        model = self.model
        cfg = self.controller.config
        stance = np.stack([model.actuator_gainprm[:, 0], -model.actuator_biasprm[:, 2]], axis=1)
        swing = stance.copy()
        for a in range(model.nu):
            group = cfg.servo_for(model.joint(int(model.actuator_trnid[a, 0])).name)
            if group.swing_kp is not None:
                swing[a, 0] = group.swing_kp
            if group.swing_kv is not None:
                swing[a, 1] = group.swing_kv
        self._gains_stance, self._gains_swing = stance, swing
        self._leg = {
            "left": self._chain_actuators(cfg.left_sole_body),
            "right": self._chain_actuators(cfg.right_sole_body),
        }
        self._swinging: str | None = None

    def _chain_actuators(self, body_name: str) -> np.ndarray:
        """Mask of the actuators whose joint lies between the base and the body."""
        model = self.model
        joints = chain_joints(model, self._base, body_name)
        return np.array([int(model.actuator_trnid[a, 0]) in joints for a in range(model.nu)])

    def servo_gains(self) -> np.ndarray:
        """Current (kp [N m/rad], kv [N m s/rad]) of every actuator, shape (nu, 2)."""
        return np.stack([self.model.actuator_gainprm[:, 0], -self.model.actuator_biasprm[:, 2]], 1)

    def _schedule_servos(self, support: str, encoders: np.ndarray) -> None:
        """Swing gains on the swinging leg, stance gains elsewhere; the servo torque stays put.

        When a leg's gains change, its targets are moved so that kp (q_d − q) is
        the same before and after (a bumpless switch).
        """
        swinging = {"left": "right", "right": "left"}.get(support)
        if swinging == self._swinging:
            return
        gains = self._gains_stance.copy()
        if swinging is not None:
            mask = self._leg[swinging]
            gains[mask] = self._gains_swing[mask]
        model = self.model
        kp_old = model.actuator_gainprm[:, 0].copy()
        q = encoders
        qd = self.q_desired[self._act_q]
        self.q_desired[self._act_q] = q + kp_old / gains[:, 0] * (qd - q)
        model.actuator_gainprm[:, 0] = gains[:, 0]
        model.actuator_biasprm[:, 1] = -gains[:, 0]
        model.actuator_biasprm[:, 2] = -gains[:, 1]
        self._kp = gains[:, 0].copy()
        self._kv_over_kp = gains[:, 1] / gains[:, 0]
        self._swinging = swinging

    def _after_physics(self) -> None:
        """Positions of bodies/sites for the final state (mj_step leaves them one step old)."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def _check_warnings(self, t: float) -> None:
        counts = self.data.warning.number.copy()
        if (counts == self._warnings_seen).all():
            return
        new = np.nonzero(counts > self._warnings_seen)[0]
        self._warnings_seen = counts
        for i in new:
            kind = mujoco.mjtWarning(int(i))
            info = self.data.warning[i].lastinfo
            message = f"MuJoCo warning {kind.name} (info {info}) by t = {t:.3f} s"
            self.mujoco_warnings.append(message)
            if kind in _DIVERGENCE:
                raise SolverError(message + ": the physics diverged and MuJoCo reset the state")
            log.warning(message)


def _sole_ref(pose: PoseLike | SoleReference) -> SoleReference:
    if isinstance(pose, SoleReference):
        return pose
    try:
        return SoleReference(position=np.asarray(pose.position, dtype=float), yaw=float(pose.yaw))
    except AttributeError as exc:
        raise InputError(f"a sole pose needs .position and .yaw, got {pose!r}") from exc
