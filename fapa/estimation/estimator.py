"""The robot's state from its sensors: base pose and twist, CoM position and velocity, contacts.

Kinematic-inertial estimation in the manner of SEROW and Pronto, reduced to
linear filters by taking the orientation from the IMU:

1. contacts: the ankle F/T normal force with hysteresis (:class:`ContactDetector`);
2. orientation: the IMU's filtered orientation, its yaw drift removed by a
   slow fusion with the localization yaw, and its roll and pitch error by
   leveling: the terrain's patches are horizontal, so two loaded soles are
   flat, and the tilt their orientation shows through the encoders is the
   IMU's error (a datasheet's ±0.25° attitude accuracy is 4 mrad; 3 mrad of
   it had the stiff ankle servos press both soles onto an edge). At the first
   reading, the robot standing at rest, that tilt is removed at once (an
   initial alignment); afterwards it is followed with ``leveling_time``;
3. base translation: a Kalman filter (position, velocity) driven by the
   accelerometer and corrected by leg odometry — every sole in contact is
   anchored where it touched down, so base = anchor − (sole − base) from the
   encoders, and base velocity = −(velocity relative to the base of the sole
   point under its centre of pressure, the point a rocking sole turns about);
   localization, delayed, corrects the odometry frame's drift slowly (the
   offset between the odometry and the world);
4. CoM: a Kalman filter (position, velocity, unknown acceleration) driven by
   the measured contact forces (m c̈ = Σ f_contact + m g + f_ext, with
   f_ext / m the unknown acceleration, as SEROW's CoM estimator) and
   corrected by the CoM of the kinematic model at the estimated base.

The encoders are read ``encoder_latency`` late (a datasheet figure the
robot knows): they are extrapolated by that much with their velocity. A
swing sole descending a step at 0.45 m/s is otherwise estimated 0.9 mm
higher than it is from the latency alone; a sole estimated too high meets
the lower step early, while its reference still descends, and the impact
can lift the robot off its stance sole.

Nothing here reads the simulation: the input is :class:`SensorReadings`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from fapa.errors import RobotError
from fapa.estimation.contact import ContactDetector
from fapa.estimation.filters import AxisKalman, constant_acceleration, with_disturbance
from fapa.estimation.kinematics import BodyKinematics, RobotKinematics
from fapa.robot import GRAVITY
from fapa.sim.sensors import SensorReadings
from fapa.tables import positive_fields, robot_table

_G = np.array([0.0, 0.0, -GRAVITY])
MIN_SWING = 0.25
"""A contact that follows at least this long off the ground is a touchdown (a step) [s]."""


@dataclass(frozen=True)
class EstimatorParams:
    """Noise and time constants of the estimator (``[estimator]`` of ``robot.toml``).

    Attributes:
        contact_on: share of the robot's weight on a sole that starts a contact [-].
        contact_off: share below which the contact ends [-].
        base_accel_noise: accelerometer noise driving the base filter [m/s²].
        odometry_position_noise: leg-odometry base position noise [m].
        odometry_velocity_noise: leg-odometry base velocity noise [m/s].
        localization_time: time constant of the odometry-drift correction [s].
        com_accel_noise: noise of the contact-force acceleration of the CoM [m/s²].
        com_disturbance_walk: random walk of the unknown CoM acceleration [m/s²/√s].
        com_position_noise: kinematic CoM position noise [m].
        com_velocity_noise: kinematic CoM velocity noise [m/s].
        leveling_time: time constant with which the soles' apparent tilt
            corrects the IMU's roll and pitch [s].
        leveling_load: share of the weight each sole must carry for it [-].
    """

    contact_on: float = 0.15
    contact_off: float = 0.05
    base_accel_noise: float = 0.5
    odometry_position_noise: float = 0.002
    odometry_velocity_noise: float = 0.02
    localization_time: float = 1.0
    com_accel_noise: float = 0.2
    com_disturbance_walk: float = 20.0
    com_position_noise: float = 0.002
    com_velocity_noise: float = 0.05
    leveling_time: float = 0.5
    leveling_load: float = 0.25

    @classmethod
    def from_table(cls, table: dict[str, Any], where: str) -> EstimatorParams:
        """Parse ``[estimator]`` (every field optional, positive and finite).

        Raises:
            RobotError: an unknown field or a bad value.
        """
        params = positive_fields(cls, table, where)
        if not params.contact_off < params.contact_on < 1.0:
            raise RobotError(f"{where}: need contact_off < contact_on < 1")
        return params


@dataclass(frozen=True)
class Estimate:
    """The estimated state of the robot at one tick (world frame, SI units).

    Attributes:
        t: time [s].
        qpos: estimated configuration (MuJoCo layout): base pose and encoders.
        qvel: estimated velocity (MuJoCo layout).
        com: CoM position [m], (3,).
        com_velocity: CoM velocity [m/s], (3,).
        disturbance: unknown CoM acceleration, f_ext / m [m/s²], (3,).
        contacts: (left, right) soles in contact.
        contact_force: total measured contact force in the world [N], (3,).
    """

    t: float
    qpos: np.ndarray
    qvel: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    disturbance: np.ndarray
    contacts: tuple[bool, bool]
    contact_force: np.ndarray


def _pivot_velocities(
    body: BodyKinematics, wrenches: np.ndarray, offsets: np.ndarray, half: np.ndarray
) -> np.ndarray:
    """(2, 3) velocities of the sole points under the centres of pressure, base not translating.

    A loaded sole rocks about its centre of pressure rather than about its
    centre, so the point at rest is the one under the CoP: in the sensor
    frame x = −τ_y / f_z, y = τ_x / f_z (the frame on the sole surface),
    moved by the sensor's ``offsets`` to the sole centre and held inside the
    sole's ``half`` extents [m].
    """
    out = body.sole_velocities.copy()
    for i in range(2):
        fz = float(wrenches[i, 2])
        if fz <= 0.0:
            continue
        tx, ty = float(wrenches[i, 3]), float(wrenches[i, 4])
        x = min(max(float(offsets[i, 0]) - ty / fz, -float(half[0])), float(half[0]))
        y = min(max(float(offsets[i, 1]) + tx / fz, -float(half[1])), float(half[1]))
        z = float(offsets[i, 2])
        r = body.sole_rotations[i] @ np.array([x, y, z])  # the lever, world axes
        w = body.sole_angular_velocities[i]
        out[i, 0] += w[1] * r[2] - w[2] * r[1]  # ω × r
        out[i, 1] += w[2] * r[0] - w[0] * r[2]
        out[i, 2] += w[0] * r[1] - w[1] * r[0]
    return out


def _quat_yaw(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _sole_tilt(body: BodyKinematics) -> np.ndarray:
    """The mean roll and pitch (2,) [rad] of the soles in the estimated frame (world axes)."""
    # a sole turned by a small roll φ and pitch θ has its normal at (θ, −φ, 1)
    up = body.sole_rotations[:, :, 2]
    return np.array([-(up[0, 1] + up[1, 1]), up[0, 0] + up[1, 0]]) / 2.0


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class StateEstimator:
    """Base and CoM state from the sensors (see the module docstring).

    Args:
        kinematics: the robot model at the encoders.
        mass: robot mass [kg].
        params: noise and time constants.
        dt: estimator period [s] (the control period).
        sole: the sole rectangle (length, width) [m], centred on the sole sites.
        encoder_latency: how late the encoders are read [s] (compensated).
    """

    def __init__(
        self,
        kinematics: RobotKinematics,
        mass: float,
        params: EstimatorParams,
        dt: float,
        sole: tuple[float, float],
        encoder_latency: float = 0.0,
    ) -> None:
        self.kin = kinematics
        self.encoder_latency = encoder_latency
        self._sole_half = 0.5 * np.asarray(sole, dtype=float)
        # how an acceleration over one period moves (position, velocity[, disturbance])
        self._accel_effect = np.array([0.5 * dt * dt, dt])
        self._com_effect = np.array([0.5 * dt * dt, dt, 0.0])
        self.mass = mass
        self.params = params
        self.dt = dt
        p = params
        weight = mass * GRAVITY
        self.contact = ContactDetector(p.contact_on * weight, p.contact_off * weight)
        self.touchdowns = [0, 0]
        """Touchdowns (left, right) since the start, each after ≥ MIN_SWING off the ground."""
        F, Q = constant_acceleration(dt, p.base_accel_noise)
        self._base = AxisKalman(F, Q, np.diag([1e-6, 1e-4]))
        F, Q = with_disturbance(dt, p.com_accel_noise, p.com_disturbance_walk)
        self._com = AxisKalman(F, Q, np.diag([1e-6, 1e-4, 1.0]))
        self._anchors: list[np.ndarray | None] = [None, None]
        self._lift_off = [0.0, 0.0]
        self._offset = np.zeros(3)
        self._yaw_offset = 0.0
        self._tilt = np.zeros(2)
        """Estimated roll and pitch error of the IMU's orientation [rad] (world axes)."""
        self._history: deque[tuple[float, np.ndarray, float]] = deque(maxlen=64)
        self._started = False
        self.unexplained_velocity = np.zeros(3)
        """Σ over ticks of the CoM velocity change not explained by contacts and gravity [m/s]."""

    # -- pieces ----------------------------------------------------------------

    def _orientation(self, quat: np.ndarray) -> np.ndarray:
        """IMU orientation with its estimated yaw offset and tilt removed (w, x, y, z)."""
        half = 0.5 * self._yaw_offset
        dz = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
        out = np.empty(4)
        mujoco.mju_mulQuat(out, dz, quat)
        angle = math.hypot(self._tilt[0], self._tilt[1])
        if angle > 0.0:
            level = np.empty(4)
            mujoco.mju_axisAngle2Quat(
                level, np.array([-self._tilt[0], -self._tilt[1], 0.0]) / angle, angle
            )
            mujoco.mju_mulQuat(out, level, out.copy())
        return out

    @property
    def tilt(self) -> np.ndarray:
        """The estimated roll and pitch error of the IMU's orientation (2,) [rad]."""
        return self._tilt.copy()

    def _level(self, body: BodyKinematics, normal: np.ndarray, contacts: tuple[bool, bool]) -> None:
        """Move the tilt estimate toward the mean tilt of the soles when both are loaded."""
        p = self.params
        if not all(contacts) or float(min(normal)) < p.leveling_load * self.mass * GRAVITY:
            return
        self._tilt = self._tilt + min(1.0, self.dt / p.leveling_time) * _sole_tilt(body)

    def _start(self, r: SensorReadings, soles: np.ndarray) -> None:
        loc = r.localization
        if loc is None:
            raise RobotError("the estimator needs a localization sample to start")
        self._yaw_offset = _wrap(_quat_yaw(loc.quaternion) - _quat_yaw(r.orientation))
        self._base.x[0] = loc.position
        self._anchors = [loc.position + soles[0], loc.position + soles[1]]
        self._started = True

    def _odometry(self, soles: np.ndarray, vels: np.ndarray, weights: np.ndarray) -> None:
        """Correct the base filter with the position and velocity of the anchored soles."""
        p = self.params
        total = float(weights.sum())
        if total <= 0.0:
            return
        pos, vel = np.zeros(3), np.zeros(3)
        for w, a, s, v in zip(weights, self._anchors, soles, vels, strict=True):
            if w > 0:
                pos = pos + w * (a - s)
                vel = vel - w * v
        self._base.update(0, pos / total, p.odometry_position_noise**2)
        self._base.update(1, vel / total, p.odometry_velocity_noise**2)

    def _localize(self, r: SensorReadings) -> None:
        """Pull the odometry frame toward the delayed localization, with time constant τ."""
        loc = r.localization
        if loc is None or not self._history:
            return
        _, pos, yaw = self._nearest(loc.stamp)
        gain = min(1.0, self.dt / self.params.localization_time)
        self._offset += gain * (loc.position - (pos + self._offset))
        yaw_err = _wrap(_quat_yaw(loc.quaternion) - yaw)
        self._yaw_offset = _wrap(self._yaw_offset + gain * yaw_err)

    def _nearest(self, stamp: float) -> tuple[float, np.ndarray, float]:
        """The history entry nearest in time to ``stamp`` (the older of two as near)."""
        history = self._history
        newest = len(history) - 1
        # entries are one period apart: only the two around the stamp can be the nearest
        back = min(newest, max(0, int((history[-1][0] - stamp) / self.dt)))
        best = history[newest - back]
        for k in (back + 1, back - 1):
            if 0 <= k <= newest:
                h = history[newest - k]
                d, d_best = abs(h[0] - stamp), abs(best[0] - stamp)
                if d < d_best or (d == d_best and k > back):
                    best = h
        return best

    # -- update ----------------------------------------------------------------

    def update(self, r: SensorReadings) -> Estimate:
        """The estimate after the readings of one tick."""
        if self.encoder_latency > 0.0:
            r = replace(r, q=r.q + self.encoder_latency * r.dq)
        normal = r.wrenches[:, 2]
        was = tuple(self.contact.state)
        if not self._started:
            # the robot starts at rest, both soles flat on horizontal patches: the tilt
            # they show is the IMU's error, removed at once (an initial alignment)
            first = self.kin.evaluate(self._orientation(r.orientation), r.q, r.gyro, r.dq)
            self._tilt = self._tilt + _sole_tilt(first)
            self._start(
                r, self.kin.evaluate(self._orientation(r.orientation), r.q, r.gyro, r.dq).soles
            )
            contacts = (True, True)
        else:
            contacts = self.contact.update(normal)
        quat = self._orientation(r.orientation)
        body = self.kin.evaluate(quat, r.q, r.gyro, r.dq)
        self._level(body, normal, contacts)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        acc_world = rot.reshape(3, 3) @ r.accelerometer + _G
        if self._ticks > 0:
            self._base.predict(self._accel_effect[:, None] * acc_world[None, :])
        for i in range(2):
            if contacts[i] and not was[i]:
                if r.t - self._lift_off[i] >= MIN_SWING:
                    self.touchdowns[i] += 1
                self._anchors[i] = self._base.x[0] + body.soles[i]
            elif not contacts[i]:
                if was[i]:
                    self._lift_off[i] = r.t
                self._anchors[i] = None
        weights = np.array([max(normal[i], 0.0) if contacts[i] else 0.0 for i in range(2)])
        pivots = _pivot_velocities(body, r.wrenches, self.kin.wrench_offsets, self._sole_half)
        self._odometry(body.soles, pivots, weights)
        self._history.append((r.t, self._base.x[0].copy(), _quat_yaw(quat)))
        self._localize(r)
        base_pos = self._base.x[0] + self._offset
        base_vel = self._base.x[1].copy()
        force = sum(body.sole_rotations[i] @ r.wrenches[i, :3] for i in range(2))
        return self._com_update(r, body, quat, base_pos, base_vel, np.asarray(force), contacts)

    def _com_update(
        self,
        r: SensorReadings,
        body: Any,
        quat: np.ndarray,
        base_pos: np.ndarray,
        base_vel: np.ndarray,
        force: np.ndarray,
        contacts: tuple[bool, bool],
    ) -> Estimate:
        p, dt, com = self.params, self.dt, self._com
        c_kin = base_pos + body.com
        v_kin = base_vel + body.com_velocity
        if not self._com_started:
            com.x[0], com.x[1] = c_kin, v_kin
            self._com_started = True
        u = force / self.mass + _G
        v_before = com.x[1].copy()
        if self._ticks > 0:
            com.predict(self._com_effect[:, None] * u[None, :])
        else:
            u = np.zeros(3)
        self._ticks += 1
        com.update(0, c_kin, p.com_position_noise**2)
        com.update(1, v_kin, p.com_velocity_noise**2)
        self.last_unexplained = com.x[1] - v_before - dt * u
        self.unexplained_velocity += self.last_unexplained
        return Estimate(
            t=r.t,
            qpos=self.kin.configuration(base_pos, quat, r.q),
            qvel=self.kin.velocity(base_vel, r.gyro, r.dq),
            com=com.x[0].copy(),
            com_velocity=com.x[1].copy(),
            disturbance=com.x[2].copy(),
            contacts=contacts,
            contact_force=force,
        )

    _com_started = False
    _ticks = 0
    last_unexplained = np.zeros(3)
    """CoM velocity change of the last tick not explained by contacts and gravity [m/s]."""


def estimator_params(robot_extra: dict[str, Any], robot_name: str) -> EstimatorParams:
    """The estimator parameters of a robot from its ``robot.toml`` (defaults where absent)."""
    return EstimatorParams.from_table(*robot_table(robot_extra, "estimator", robot_name))
