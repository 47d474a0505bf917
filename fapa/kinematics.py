"""Whole-body kinematic controller: CoM and swing-foot references → joint velocities q̇*.

The controller is a differential inverse kinematics QP solved with mink on the
MuJoCo model of the robot, evaluated at the *measured* configuration. Every
task asks for a displacement over one control period ``dt``

    J Δq = dt · (v* + K (x* − x))

(feed-forward velocity plus proportional feedback on the measured error), the
QP minimises the weighted sum of the task residuals under mink's joint
position and velocity limits, and q̇* = Δq / dt. Tasks, by decreasing weight:

- stance sole(s): held (zero velocity; flat), a high weight;
- CoM: reference position and feed-forward velocity;
- swing sole: position, yaw, sole kept flat;
- pelvis and torso orientation: upright, yaw between the feet;
- posture: toward the walking posture, arms and head held harder than legs.

Pinocchio (built from the same URDF as the MuJoCo model) gives the measured
centroidal quantities: :class:`PinocchioCentroidal` maps MuJoCo ``qpos`` /
``qvel`` to Pinocchio's ``q`` / ``v`` (joint order by name; quaternion wxyz →
xyzw; free-joint linear velocity world → base frame) and computes the CoM and
its velocity; the joint velocity limits come from its URDF parse too.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Literal

import mink
import mujoco
import numpy as np
import pinocchio as pin

from fapa import robot_model
from fapa.errors import InputError, SolverError
from fapa.ik import JointLimits, LinearTask, PostureTask, objective, solve_qp, weights
from fapa.robot import RobotParams

log = logging.getLogger(__name__)

Support = Literal["double", "left", "right"]
SUPPORTS: tuple[str, ...] = ("double", "left", "right")


# --------------------------------------------------------------------------- Pinocchio


class PinocchioCentroidal:
    """Pinocchio model of the robot and the MuJoCo → Pinocchio state map.

    Args:
        model: the MuJoCo model (its joints are matched to the URDF's by name).
        robot: the robot whose ``[model].urdf`` is parsed.
    """

    def __init__(self, model: mujoco.MjModel, robot: RobotParams) -> None:
        cfg = robot_model.model_config(robot)
        # the URDF text of the MuJoCo model (with the sole links it may add)
        self.model = pin.buildModelFromXML(robot_model.robot_urdf(cfg), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if len(free) != 1:
            raise InputError(f"expected one free joint in the MuJoCo model, found {len(free)}")
        self._mj_free_q = int(model.jnt_qposadr[free[0]])
        self._mj_free_v = int(model.jnt_dofadr[free[0]])
        q_idx = np.zeros(self.model.nq - 7, dtype=int)
        v_idx = np.zeros(self.model.nv - 6, dtype=int)
        for jid in range(2, self.model.njoints):
            name = self.model.names[jid]
            joint = self.model.joints[jid]
            if joint.nq != 1 or joint.nv != 1:
                raise InputError(f"joint {name!r}: only 1-dof joints are mapped")
            try:
                mj = model.joint(name)
            except KeyError as exc:
                raise InputError(f"Pinocchio joint {name!r} is not in the MuJoCo model") from exc
            q_idx[joint.idx_q - 7] = model.jnt_qposadr[mj.id]
            v_idx[joint.idx_v - 6] = model.jnt_dofadr[mj.id]
        self._q_idx = q_idx
        self._v_idx = v_idx
        self.mass = float(pin.computeTotalMass(self.model))
        """Total mass [kg]."""

    def to_pinocchio(
        self, qpos: np.ndarray, qvel: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio (q, v) of a MuJoCo (qpos, qvel)."""
        fq, fv = self._mj_free_q, self._mj_free_v
        q = np.empty(self.model.nq)
        q[:3] = qpos[fq : fq + 3]
        w, x, y, z = qpos[fq + 3 : fq + 7]
        q[3:7] = (x, y, z, w)
        q[7:] = qpos[self._q_idx]
        v = np.zeros(self.model.nv)
        if qvel is not None:
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, qpos[fq + 3 : fq + 7])
            # MuJoCo: linear velocity in the world frame, angular in the body frame;
            # Pinocchio: both in the base frame.
            v[:3] = rot.reshape(3, 3).T @ qvel[fv : fv + 3]
            v[3:6] = qvel[fv + 3 : fv + 6]
            v[6:] = qvel[self._v_idx]
        return q, v

    def com(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CoM position [m] and velocity [m/s], world frame, of a MuJoCo state."""
        q, v = self.to_pinocchio(qpos, qvel)
        c = pin.centerOfMass(self.model, self.data, q, v)
        return np.array(c), np.array(self.data.vcom[0])

    def velocity_limits(self) -> dict[str, float]:
        """URDF joint velocity limits [rad/s] by joint name."""
        out = {}
        for jid in range(2, self.model.njoints):
            iv = self.model.joints[jid].idx_v
            out[self.model.names[jid]] = float(self.model.velocityLimit[iv])
        return out


# --------------------------------------------------------------------------- references


def _vec3(value: object, what: str) -> np.ndarray:
    if type(value) is np.ndarray and value.shape == (3,) and value.dtype == np.float64:
        arr = value  # the common case, checked without NumPy calls
    else:
        arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not all(map(math.isfinite, arr.tolist())):
        raise InputError(f"{what} must be 3 finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class SoleReference:
    """Reference of one sole: the centre of its rectangle, sole flat on a horizontal plane.

    Attributes:
        position: sole centre in the world [m], (3,).
        yaw: sole orientation about the vertical [rad].
        velocity: linear velocity of the sole centre [m/s], (3,).
        yaw_rate: yaw rate [rad/s].
    """

    position: np.ndarray
    yaw: float = 0.0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rate: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "sole position"))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "sole velocity"))
        object.__setattr__(self, "yaw", float(self.yaw))
        object.__setattr__(self, "yaw_rate", float(self.yaw_rate))


@dataclass(frozen=True)
class WholeBodyReference:
    """What the whole-body controller tracks at one control tick.

    Attributes:
        com: CoM reference position in the world [m], (3,).
        com_velocity: CoM reference velocity [m/s], (3,) (feed-forward).
        left: left sole reference.
        right: right sole reference.
        support: ``"double"``, ``"left"`` (left foot on the ground, right
            swinging) or ``"right"``.
        zmp: ZMP of the gait generator [m], (3,), if known: it splits the
            load between the soles in double support (torque feed-forward).
    """

    com: np.ndarray
    com_velocity: np.ndarray
    left: SoleReference
    right: SoleReference
    support: Support = "double"
    zmp: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "com", _vec3(self.com, "CoM reference"))
        object.__setattr__(self, "com_velocity", _vec3(self.com_velocity, "CoM velocity"))
        if self.zmp is not None:
            object.__setattr__(self, "zmp", _vec3(self.zmp, "ZMP reference"))
        if self.support not in SUPPORTS:
            raise InputError(f"unknown support {self.support!r}; expected one of {SUPPORTS}")


@dataclass(frozen=True)
class WholeBodyGains:
    """Feedback gains [1/s] and task weights [-] of the whole-body controller.

    Attributes:
        com: CoM feedback gain on the measured CoM [1/s].
        swing_position: swing-sole position feedback gain on the measured sole [1/s].
        swing_orientation: swing-sole orientation feedback gain [1/s].
        stance: gain pressing a stance sole to the terrain height of its
            reference and laying it flat; it is held where it stands horizontally [1/s].
        base_orientation: pelvis and torso orientation gain [1/s].
        posture: posture gain [1/s].
        com_weight: weight of the CoM task [1/m].
        stance_weight: weight of a stance-sole task [1/m, 1/rad].
        swing_weight: weight of the swing-sole task [1/m, 1/rad].
        base_weight: weight of the pelvis orientation task [1/rad].
        torso_weight: weight of the torso orientation task [1/rad].
        leg_posture_weight: posture weight of the leg joints (between the base
            and a sole) [1/rad].
        upper_posture_weight: posture weight of the other joints (arms, head, torso) [1/rad].
        damping: Levenberg-Marquardt damping of the QP [-].
        velocity_scale: fraction of the URDF joint velocity limits allowed [-].
        feedforward_smoothing: time constant of the low-pass on the desired
            acceleration of the inverse-dynamics feed-forward [s] (0: none; see
            :class:`fapa.feedforward.InverseDynamics`).
    """

    com: float = 20.0
    swing_position: float = 30.0
    swing_orientation: float = 30.0
    stance: float = 20.0
    base_orientation: float = 10.0
    posture: float = 5.0
    com_weight: float = 10.0
    stance_weight: float = 100.0
    swing_weight: float = 10.0
    base_weight: float = 20.0
    torso_weight: float = 20.0
    leg_posture_weight: float = 1e-2
    upper_posture_weight: float = 1.0
    damping: float = 1e-6
    velocity_scale: float = 1.0
    feedforward_smoothing: float = 0.0


def robot_gains(robot: RobotParams) -> WholeBodyGains:
    """The defaults with the robot's ``[controller]`` table of ``robot.toml`` over them.

    Raises:
        InputError: a field that is not one of :class:`WholeBodyGains` or not a number.
    """
    table = robot.extra.get("controller", {})
    names = {f.name for f in fields(WholeBodyGains)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise InputError(
            f"robots/{robot.name}/robot.toml [controller]: unknown field(s) {unknown}; "
            f"expected some of {sorted(names)}"
        )
    try:
        return WholeBodyGains(**{k: float(v) for k, v in table.items()})
    except (TypeError, ValueError) as exc:
        raise InputError(f"robots/{robot.name}/robot.toml [controller]: {exc}") from exc


@dataclass(frozen=True)
class WholeBodySolution:
    """Result of one whole-body IK solve.

    Attributes:
        velocity: q̇*, MuJoCo tangent layout (nv,): base linear velocity in the
            world [m/s], base angular velocity in the base frame [rad/s], joint
            velocities [rad/s].
        found: whether the QP solver found a solution.
        solve_time: wall time of the whole solve [s].
        com_error: reference minus current CoM [m], (3,).
        left_error: left sole position [m] and orientation [rad] error, (6,)
            (reference minus current pose).
        right_error: right sole error, (6,).
    """

    velocity: np.ndarray
    found: bool
    solve_time: float
    com_error: np.ndarray
    left_error: np.ndarray
    right_error: np.ndarray


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation matrix about the vertical by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``current`` to ``target`` [rad] (log of R* Rᵀ)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).reshape(-1))
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def yaw_of(rotation: np.ndarray) -> float:
    """Yaw [rad] of a rotation matrix (heading of its x axis)."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def mean_yaw(a: float, b: float) -> float:
    """Yaw halfway between two yaws [rad], wrap-safe."""
    return a + 0.5 * math.atan2(math.sin(b - a), math.cos(b - a))


def chain_joints(model: mujoco.MjModel, base: int, body_name: str) -> set[int]:
    """Ids of the joints on the kinematic chain from body ``base`` (excluded) to a body."""
    body = model.body(body_name).id
    joints: set[int] = set()
    while body > 0 and body != base:
        start, count = model.body_jntadr[body], model.body_jntnum[body]
        joints.update(range(start, start + count))
        body = model.body_parentid[body]
    return joints


# --------------------------------------------------------------------------- controller


class WholeBodyController:
    """Differential IK of a full-body robot with mink, at the measured configuration.

    Args:
        model: MuJoCo model of the robot (from :func:`fapa.sim.mjcf.build_model`).
        robot: the robot's parameters (its ``[model]`` table names bodies and posture).
        gains: feedback gains and task weights (default: :func:`robot_gains`).
        solver: a qpsolvers solver name (``daqp`` is the fastest here).

    Raises:
        InputError: a model without the sole sites or base body of the robot.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: RobotParams,
        gains: WholeBodyGains | None = None,
        solver: str = "daqp",
    ) -> None:
        self.model = model
        self.robot = robot
        self.gains = gains if gains is not None else robot_gains(robot)
        self.solver = solver
        cfg = robot_model.model_config(robot)
        self.config = cfg
        self.configuration = mink.Configuration(model)
        self.pinocchio = PinocchioCentroidal(model, robot)
        try:
            self._left_site = model.site(robot_model.LEFT_SOLE_SITE).id
            self._right_site = model.site(robot_model.RIGHT_SOLE_SITE).id
            self._base_body = model.body(cfg.base_body).id
            self._torso_body = model.body(cfg.torso_body).id
        except KeyError as exc:
            raise InputError(f"model lacks a body or site the controller needs: {exc}") from exc
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._free_v = int(model.jnt_dofadr[free[0]])
        self.posture = self.walking_posture()
        """Walking posture qpos (base part: the model's qpos0)."""
        g = self.gains
        upper = np.zeros(model.nv)
        legs = self._chain_joints(cfg.left_sole_body) | self._chain_joints(cfg.right_sole_body)
        for j in range(model.njnt):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            upper[model.jnt_dofadr[j]] = (
                g.leg_posture_weight if j in legs else g.upper_posture_weight
            )
        self._posture_cost = upper
        self._com_cost = np.full(3, g.com_weight)
        self._com_task = LinearTask(self._com_cost)
        self._posture_task = PostureTask(model, cost=upper, gain=0.05)
        self._posture_task.set_target(self.posture)
        self._left_task = LinearTask(np.ones(6))
        self._right_task = LinearTask(np.ones(6))
        self._base_task = LinearTask(np.full(3, g.base_weight))
        self._torso_task = LinearTask(np.full(3, g.torso_weight))
        vmax = {
            name: g.velocity_scale * v
            for name, v in self.pinocchio.velocity_limits().items()
            if np.isfinite(v) and v < 1e3
        }
        self.limits = JointLimits(model, 0.5, vmax)
        """mink's joint position (gain 0.5) and velocity limits."""
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    # -- helpers -------------------------------------------------------------------

    def _chain_joints(self, body_name: str) -> set[int]:
        """The joints between the base and a body (a leg: the base to a sole)."""
        return chain_joints(self.model, self._base_body, body_name)

    def walking_posture(self) -> np.ndarray:
        """The walking posture of ``robot.toml`` as a qpos (base from the model's qpos0)."""
        q = self.model.qpos0.copy()
        for name, value in self.config.posture:
            try:
                j = self.model.joint(name)
            except KeyError as exc:
                raise InputError(f"posture names an unknown joint {name!r}") from exc
            q[self.model.jnt_qposadr[j.id]] = value
        return q

    def sole_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Sole centre position [m] and rotation matrix of the last solved configuration."""
        site = self._left_site if side == "left" else self._right_site
        data = self.configuration.data
        return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()

    def _sole_rows(
        self,
        site: int,
        ref: SoleReference,
        stance: bool,
        dt: float,
        g: WholeBodyGains,
        to_reference: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        data = self.configuration.data
        jac = np.empty((6, self.model.nv))
        mujoco.mj_jacSite(self.model, data, jac[:3], jac[3:], site)
        pos = data.site_xpos[site]
        rot = data.site_xmat[site].reshape(3, 3)
        if stance:
            # held where it stands horizontally (no dragging of a loaded sole),
            # pressed to the terrain height of its reference, kept flat
            if to_reference:
                target_pos, target_yaw = ref.position, ref.yaw
            else:
                target_pos = np.array([pos[0], pos[1], ref.position[2]])
                target_yaw = yaw_of(rot)
            err = np.concatenate([target_pos - pos, rotation_error(yaw_rotation(target_yaw), rot)])
            return jac, dt * g.stance * err, weights(6, g.stance_weight), err
        err = np.concatenate([ref.position - pos, rotation_error(yaw_rotation(ref.yaw), rot)])
        vel = np.concatenate([ref.velocity, [0.0, 0.0, ref.yaw_rate]])
        disp = dt * (
            vel + np.concatenate([g.swing_position * err[:3], g.swing_orientation * err[3:]])
        )
        return jac, disp, weights(6, g.swing_weight), err

    def _orientation_rows(
        self, body: int, yaw: float, dt: float, g: WholeBodyGains
    ) -> tuple[np.ndarray, np.ndarray]:
        data = self.configuration.data
        mujoco.mj_jacBody(self.model, data, None, self._jacr, body)
        rot = data.xmat[body].reshape(3, 3)
        err = rotation_error(yaw_rotation(yaw), rot)
        return self._jacr.copy(), dt * g.base_orientation * err

    # -- solve ---------------------------------------------------------------------

    def solve(
        self,
        qpos: np.ndarray,
        ref: WholeBodyReference,
        dt: float,
        gains: WholeBodyGains | None = None,
        stance_to_reference: bool = False,
    ) -> WholeBodySolution:
        """q̇* that moves the configuration ``qpos`` toward the references over ``dt``.

        Every task feeds back the configuration it is given: in the plant that
        is the measured one, so the CoM and swing-sole errors are measured errors.

        Args:
            qpos: configuration (MuJoCo layout, nq), measured in closed loop.
            ref: the references of this tick.
            dt: control period [s].
            gains: gains for this solve only (default: the controller's).
            stance_to_reference: pull the stance soles to their references (not
                only to the terrain height and flat, holding them in place).

        Raises:
            InputError: a non-positive ``dt`` or a wrongly sized ``qpos``.
            SolverError: the QP solver failed.
        """
        if dt <= 0:
            raise InputError(f"control period dt must be > 0, got {dt}")
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (self.model.nq,):
            raise InputError(f"qpos must have shape ({self.model.nq},), got {qpos.shape}")
        start = time.perf_counter()
        g = self.gains if gains is None else gains
        conf = self.configuration
        conf.update(qpos)
        data = conf.data
        mujoco.mj_jacSubtreeCom(self.model, data, self._jacp, 1)
        com_error = ref.com - data.subtree_com[1]
        self._com_task.set(
            self._jacp.copy(),
            dt * (ref.com_velocity + g.com * com_error),
            weights(3, g.com_weight),
        )
        left_stance = ref.support in ("double", "left")
        right_stance = ref.support in ("double", "right")
        jl, dl, wl, el = self._sole_rows(
            self._left_site, ref.left, left_stance, dt, g, stance_to_reference
        )
        jr, dr, wr, er = self._sole_rows(
            self._right_site, ref.right, right_stance, dt, g, stance_to_reference
        )
        self._left_task.set(jl, dl, wl)
        self._right_task.set(jr, dr, wr)
        yaw = mean_yaw(ref.left.yaw, ref.right.yaw)
        jb, db = self._orientation_rows(self._base_body, yaw, dt, g)
        self._base_task.set(jb, db, weights(3, g.base_weight))
        jt, dtor = self._orientation_rows(self._torso_body, yaw, dt, g)
        self._torso_task.set(jt, dtor, weights(3, g.torso_weight))
        self._posture_task.gain = min(1.0, g.posture * dt)
        tasks = [
            self._com_task,
            self._left_task,
            self._right_task,
            self._base_task,
            self._torso_task,
            self._posture_task,
        ]
        velocity = self._solve_qp(tasks, dt, g.damping)
        return WholeBodySolution(
            velocity=velocity,
            found=True,
            solve_time=time.perf_counter() - start,
            com_error=com_error,
            left_error=el,
            right_error=er,
        )

    def _solve_qp(self, tasks: list[mink.Task], dt: float, damping: float) -> np.ndarray:
        """q̇* of the IK QP (:mod:`fapa.ik`): mink's objective, the joint limits as bounds."""
        conf = self.configuration
        H, c = objective(conf, tasks, damping)
        lower, upper = self.limits.bounds(conf.q, dt)
        x = solve_qp(H, c, lower, upper, self.solver)
        velocity: np.ndarray = x / dt
        return velocity

    def initial_configuration(
        self,
        left: SoleReference,
        right: SoleReference,
        com_height: float,
        iterations: int = 600,
        tolerance: float = 1e-5,
    ) -> np.ndarray:
        """A configuration with both soles flat at the given poses, the CoM above their midpoint.

        Solved by iterating the IK kinematically from the walking posture.

        Args:
            left: left sole pose (its ``position[2]`` is the terrain height there).
            right: right sole pose.
            com_height: CoM height above the mean sole height [m].
            iterations: IK iterations at most.
            tolerance: largest sole/CoM position error accepted [m] (orientation [rad]).

        Raises:
            SolverError: the soles/CoM could not be reached within ``tolerance``.
        """
        model = self.model
        q = self.posture.copy()
        yaw = mean_yaw(left.yaw, right.yaw)
        # place the base so that the soles' midpoint is under the target
        conf = self.configuration
        q[:3] = 0.0
        q[3:7] = (1.0, 0.0, 0.0, 0.0)
        conf.update(q)
        mid_local = 0.5 * (
            conf.data.site_xpos[self._left_site] + conf.data.site_xpos[self._right_site]
        )
        mid = 0.5 * (left.position + right.position)
        q[:3] = mid - yaw_rotation(yaw) @ mid_local
        q[3:7] = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        target = np.array([mid[0], mid[1], mid[2] + com_height])
        ref = WholeBodyReference(
            com=target,
            com_velocity=np.zeros(3),
            left=SoleReference(left.position, left.yaw),
            right=SoleReference(right.position, right.yaw),
            support="double",
        )
        dt = 0.02
        k = 0.5 / dt
        gains = replace(self.gains, com=k, stance=k, base_orientation=k, posture=0.1 * k)
        err = np.inf
        for _ in range(iterations):
            sol = self.solve(q, ref, dt, gains=gains, stance_to_reference=True)
            err = max(
                float(np.max(np.abs(sol.com_error))),
                float(np.max(np.abs(sol.left_error))),
                float(np.max(np.abs(sol.right_error))),
            )
            if err < tolerance:
                break
            mujoco.mj_integratePos(model, q, sol.velocity, dt)
        if err >= tolerance:
            raise SolverError(
                f"no initial configuration within {tolerance} m of the sole/CoM targets "
                f"(left {left.position}, right {right.position}, CoM height {com_height} m): "
                f"largest error {err:.2e}"
            )
        return q
