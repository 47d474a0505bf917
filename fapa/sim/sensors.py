"""The robot's sensors as MuJoCo ``<sensor>`` elements, read through noise, bias and latency.

What a full-body robot measures (nothing else reaches its controller):

- joint encoders: position and velocity of every actuated joint;
- a base IMU: angular velocity (gyro) and specific force (accelerometer) in
  the IMU frame, and the orientation its on-board filter gives;
- a 6-axis force/torque sensor between each ankle and its sole, in the sole frame;
- localization: the base pose from motion capture or visual-inertial
  odometry, at a lab's rate and latency.

No sensor gives the base's linear velocity or the CoM. :class:`SensorSuite`
samples ``data.sensordata`` after every physics step into a ring buffer and
builds each :class:`SensorReadings` from the samples ``latency`` old, adding
white noise and a bias drawn once per run (``ideal`` sensing: the same
sensors, with neither). Values per robot: ``[sensing]`` of ``robot.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

import mujoco
import numpy as np

from fapa.errors import RobotError
from fapa.tables import robot_table

Sensing = Literal["noisy", "ideal"]
SENSINGS: tuple[str, ...] = get_args(Sensing)

IMU_SITE = "imu"
LOCALIZATION_SITE = "localization"
FT_SITES = ("left_ft", "right_ft")


@dataclass(frozen=True)
class Channel:
    """Noise model of one sensor channel (SI units of the channel: rad, rad/s, m/s², N, N m, m).

    Attributes:
        noise: standard deviation of the white noise per sample.
        bias: standard deviation of the constant bias drawn once per run.
        latency: delay between the physical quantity and its reading [s].
    """

    noise: float = 0.0
    bias: float = 0.0
    latency: float = 0.0


@dataclass(frozen=True)
class SensingParams:
    """The sensing model of a robot (``[sensing]`` of ``robot.toml``).

    Attributes:
        encoder_position: joint encoder position [rad].
        encoder_velocity: joint velocity from the drives [rad/s].
        gyro: IMU angular velocity [rad/s].
        accelerometer: IMU specific force [m/s²].
        orientation: IMU on-board filter orientation, per axis [rad]; its yaw
            bias also drifts by ``yaw_drift``.
        yaw_drift: random walk of the IMU yaw [rad/√s].
        force: ankle force/torque sensor, force [N].
        torque: ankle force/torque sensor, torque [N m].
        localization_position: base position from localization [m].
        localization_orientation: base orientation from localization, per axis [rad];
            a localization sample is one pose, so it takes the position's latency.
        localization_rate: localization samples per second [Hz] (≤ 100).
    """

    encoder_position: Channel = Channel()
    encoder_velocity: Channel = Channel()
    gyro: Channel = Channel()
    accelerometer: Channel = Channel()
    orientation: Channel = Channel()
    yaw_drift: float = 0.0
    force: Channel = Channel()
    torque: Channel = Channel()
    localization_position: Channel = Channel()
    localization_orientation: Channel = Channel()
    localization_rate: float = 100.0

    @classmethod
    def from_table(cls, table: dict[str, Any], where: str) -> SensingParams:
        """Parse ``[sensing]``: one sub-table per channel with noise, bias, latency.

        Raises:
            RobotError: an unknown channel or field, or a negative or non-finite value.
        """
        values: dict[str, Any] = {}
        names = [f.name for f in fields(cls)]
        for key, raw in table.items():
            if key not in names:
                raise RobotError(
                    f"{where}: unknown sensing entry {key!r}; known: {', '.join(names)}"
                )
            if isinstance(raw, dict):
                unknown = set(raw) - {"noise", "bias", "latency"}
                if unknown:
                    raise RobotError(
                        f"{where}.{key}: unknown field {sorted(unknown)[0]!r}; "
                        "known: noise, bias, latency"
                    )
                values[key] = Channel(
                    **{k: _nonneg(v, f"{where}.{key}.{k}") for k, v in raw.items()}
                )
            else:
                values[key] = _nonneg(raw, f"{where}.{key}")
        params = cls(**values)
        if not 0.0 < params.localization_rate <= 100.0:
            raise RobotError(f"{where}.localization_rate must be in (0, 100] Hz")
        return params

    def ideal(self) -> SensingParams:
        """The same sensors (rates and latencies) without noise, bias or drift."""
        clean = {
            f.name: Channel(latency=getattr(self, f.name).latency)
            for f in fields(self)
            if isinstance(getattr(self, f.name), Channel)
        }
        return SensingParams(**clean, yaw_drift=0.0, localization_rate=self.localization_rate)


def _nonneg(value: Any, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise RobotError(f"{where}: expected a number, got {value!r}") from exc
    if not (math.isfinite(v) and v >= 0.0):
        raise RobotError(f"{where}: expected a finite number >= 0, got {value!r}")
    return v


def sensing_params(robot_extra: dict[str, Any], robot_name: str) -> SensingParams:
    """The sensing model of a robot from its ``robot.toml`` (defaults: ideal sensors)."""
    return SensingParams.from_table(*robot_table(robot_extra, "sensing", robot_name))


# --------------------------------------------------------------------------- model


def add_sensors(spec: mujoco.MjSpec, base_body: str, sole_bodies: tuple[str, str]) -> None:
    """Add the robot's sensors to a spec: encoders, base IMU, ankle F/T, localization.

    The IMU and localization sites sit at the base frame; each F/T site at
    its sole body's frame (the sensor between the ankle and the sole).
    """
    base = spec.body(base_body)
    base.add_site(name=IMU_SITE, size=[0.01, 0.01, 0.01], group=4)
    base.add_site(name=LOCALIZATION_SITE, size=[0.01, 0.01, 0.01], group=4)
    site = mujoco.mjtObj.mjOBJ_SITE
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_FREE:
            continue
        spec.add_sensor(
            name=f"q:{joint.name}",
            type=mujoco.mjtSensor.mjSENS_JOINTPOS,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            objname=joint.name,
        )
        spec.add_sensor(
            name=f"dq:{joint.name}",
            type=mujoco.mjtSensor.mjSENS_JOINTVEL,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            objname=joint.name,
        )
    for name, kind in (
        ("imu_gyro", mujoco.mjtSensor.mjSENS_GYRO),
        ("imu_acc", mujoco.mjtSensor.mjSENS_ACCELEROMETER),
        ("imu_quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
    ):
        spec.add_sensor(name=name, type=kind, objtype=site, objname=IMU_SITE)
    for body, ft in zip(sole_bodies, FT_SITES, strict=True):
        spec.body(body).add_site(name=ft, size=[0.01, 0.01, 0.01], group=4)
        spec.add_sensor(
            name=f"{ft}_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=site, objname=ft
        )
        spec.add_sensor(
            name=f"{ft}_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=site, objname=ft
        )
    spec.add_sensor(
        name="loc_pos",
        type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
        objtype=site,
        objname=LOCALIZATION_SITE,
    )
    spec.add_sensor(
        name="loc_quat",
        type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
        objtype=site,
        objname=LOCALIZATION_SITE,
    )


# --------------------------------------------------------------------------- readings


@dataclass(frozen=True)
class Localization:
    """One localization sample.

    Attributes:
        stamp: time the pose was true [s].
        position: base position in the world [m], (3,).
        quaternion: base orientation (w, x, y, z).
    """

    stamp: float
    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class SensorReadings:
    """What the robot's sensors give at one control tick.

    Attributes:
        t: time of the reading [s].
        q: joint positions [rad] (actuator order).
        dq: joint velocities [rad/s] (actuator order).
        gyro: IMU angular velocity in the IMU (base) frame [rad/s], (3,).
        accelerometer: IMU specific force in the IMU frame [m/s²], (3,), mean over the tick.
        orientation: IMU filter orientation (w, x, y, z).
        wrenches: (2, 6) ankle force [N] and torque [N m] (left, right), each in its
            sole frame, the force the terrain side exerts on the sole, mean over the tick.
        localization: the newest localization sample, or None if none arrived this tick.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray
    orientation: np.ndarray
    wrenches: np.ndarray
    localization: Localization | None


class _Layout:
    """Addresses of the sensors in ``sensordata``."""

    def __init__(self, model: mujoco.MjModel) -> None:
        def adr(name: str) -> slice:
            try:
                s = model.sensor(name)
            except KeyError as exc:
                raise RobotError(
                    f"model lacks the sensor {name!r}: build it with add_sensors"
                ) from exc
            return slice(int(s.adr[0]), int(s.adr[0]) + int(s.dim[0]))

        joints = [model.joint(int(j)).name for j in model.actuator_trnid[:, 0]]
        self.q = np.array([adr(f"q:{n}").start for n in joints])
        self.dq = np.array([adr(f"dq:{n}").start for n in joints])
        self.gyro, self.acc, self.quat = adr("imu_gyro"), adr("imu_acc"), adr("imu_quat")
        self.force = [adr(f"{ft}_force") for ft in FT_SITES]
        self.torque = [adr(f"{ft}_torque") for ft in FT_SITES]
        self.loc_pos, self.loc_quat = adr("loc_pos"), adr("loc_quat")


def _rotate(quat: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """quat ⊗ exp(rotvec) (w, x, y, z): a small rotation in the frame of ``quat``."""
    d = np.empty(4)
    angle = float(np.linalg.norm(rotvec))
    mujoco.mju_axisAngle2Quat(d, rotvec / max(angle, 1e-300), angle)
    out = np.empty(4)
    mujoco.mju_mulQuat(out, quat, d)
    return out


class SensorSuite:
    """Samples the sensors after each physics step and serves readings with noise and latency.

    Args:
        model: the robot model (built with :func:`add_sensors`).
        params: the sensing model.
        control_dt: control period [s] (the readings' averaging window).
        seed: seed of the noise and the biases.
    """

    def __init__(
        self, model: mujoco.MjModel, params: SensingParams, control_dt: float, seed: int = 0
    ) -> None:
        self.params = params
        self._layout = _Layout(model)
        h = float(model.opt.timestep)
        self._h = h
        self._per_tick = max(1, round(control_dt / h))
        p = params
        self._lag = {
            name: round(getattr(p, name).latency / h)
            for name in (
                "encoder_position",
                "encoder_velocity",
                "gyro",
                "accelerometer",
                "orientation",
                "force",
                "localization_position",
            )
        }
        depth = max(self._lag.values()) + self._per_tick + 1
        # ring buffer of (time, sensordata) rows, newest at index self._count - 1 (mod depth)
        self._times = np.zeros(depth)
        self._rows = np.zeros((depth, model.nsensordata))
        self._count = 0
        self._rng = np.random.default_rng(seed)
        nu = len(self._layout.q)
        rng = self._rng
        self._bias = {
            "q": rng.normal(0.0, 1.0, nu) * p.encoder_position.bias,
            "dq": rng.normal(0.0, 1.0, nu) * p.encoder_velocity.bias,
            "gyro": rng.normal(0.0, 1.0, 3) * p.gyro.bias,
            "acc": rng.normal(0.0, 1.0, 3) * p.accelerometer.bias,
            "orientation": rng.normal(0.0, 1.0, 3) * p.orientation.bias,
            "force": rng.normal(0.0, 1.0, (2, 3)) * p.force.bias,
            "torque": rng.normal(0.0, 1.0, (2, 3)) * p.torque.bias,
            "loc_pos": rng.normal(0.0, 1.0, 3) * p.localization_position.bias,
            "loc_rot": rng.normal(0.0, 1.0, 3) * p.localization_orientation.bias,
        }
        self._yaw_walk = 0.0
        self._loc_period = 1.0 / p.localization_rate
        self._next_loc = -math.inf

    def sample(self, data: mujoco.MjData) -> None:
        """Store the sensors of the physics step just taken (call after every ``mj_step``)."""
        i = self._count % len(self._times)
        # mj_step evaluates the sensors at the start of the step it integrates
        self._times[i] = float(data.time) - self._h
        self._rows[i] = data.sensordata
        self._count += 1

    def _index(self, lag: int) -> int:
        """Ring index of the sample ``lag`` steps before the newest (the oldest kept at most)."""
        lag = min(lag, self._count - 1, len(self._times) - 1)
        return (self._count - 1 - lag) % len(self._times)

    def _at(self, lag: int) -> np.ndarray:
        return self._rows[self._index(lag)]

    def _mean(self, lag: int) -> np.ndarray:
        """The mean sample over the control tick that ends ``lag`` steps before the newest."""
        lag = min(lag, self._count - 1, len(self._times) - 1)
        n = max(1, min(self._per_tick, self._count - lag))
        rows = [(self._count - 1 - lag - k) % len(self._times) for k in range(n)]
        return self._rows[rows].mean(axis=0)

    def read(self, t: float) -> SensorReadings:
        """The readings at control time ``t`` [s] (from the samples taken so far)."""
        if self._count == 0:
            raise RobotError("no sensor sample yet: call sample() after a physics step")
        lay, p, lag, b, rng = self._layout, self.params, self._lag, self._bias, self._rng
        nu = len(lay.q)
        # the tick's standard normal draws in one call, in the order they are used
        # (encoders, gyro, accelerometer, yaw drift, orientation, wrenches): the
        # generator gives the same numbers as one call per sensor
        z = rng.normal(0, 1, 2 * nu + 22)
        q = self._at(lag["encoder_position"])[lay.q] + b["q"] + z[:nu] * p.encoder_position.noise
        dq = (
            self._at(lag["encoder_velocity"])[lay.dq]
            + b["dq"]
            + z[nu : 2 * nu] * p.encoder_velocity.noise
        )
        k = 2 * nu
        gyro = self._at(lag["gyro"])[lay.gyro] + b["gyro"] + z[k : k + 3] * p.gyro.noise
        acc_mean = self._mean(lag["accelerometer"])
        acc = acc_mean[lay.acc] + b["acc"]
        acc = acc + z[k + 3 : k + 6] * p.accelerometer.noise / math.sqrt(self._per_tick)
        self._yaw_walk += float(z[k + 6]) * p.yaw_drift * math.sqrt(self._per_tick * self._h)
        tilt = b["orientation"] + z[k + 7 : k + 10] * p.orientation.noise
        tilt[2] += self._yaw_walk
        quat = _rotate(self._at(lag["orientation"])[lay.quat], tilt)
        wrenches = np.zeros((2, 6))
        scale = 1.0 / math.sqrt(self._per_tick)
        # one mean when both sensors lag alike (column by column it is the same mean)
        same = lag["force"] == lag["accelerometer"]
        mean = acc_mean if same else self._mean(lag["force"])
        noise = z[k + 10 :].reshape(2, 6) * scale
        for i in range(2):
            wrenches[i, :3] = mean[lay.force[i]] + b["force"][i] + noise[i, :3] * p.force.noise
            wrenches[i, 3:] = mean[lay.torque[i]] + b["torque"][i] + noise[i, 3:] * p.torque.noise
        return SensorReadings(
            t=t,
            q=q,
            dq=dq,
            gyro=gyro,
            accelerometer=acc,
            orientation=quat,
            # MuJoCo's force/torque sensor gives what the child exerts on the
            # parent side; the terrain's action on the sole is its opposite
            wrenches=-wrenches,
            localization=self._localization(t),
        )

    def _localization(self, t: float) -> Localization | None:
        if t + 1e-9 < self._next_loc:
            return None
        first = self._next_loc == -math.inf
        self._next_loc = (t if first else self._next_loc) + self._loc_period
        if self._next_loc <= t + 1e-9:  # reads were missed: the next period from now
            self._next_loc = t + self._loc_period
        p, lay, b = self.params, self._layout, self._bias
        lag = self._lag["localization_position"]
        i = self._index(lag)
        stamp, raw = float(self._times[i]), self._rows[i]
        pos = (
            raw[lay.loc_pos]
            + b["loc_pos"]
            + self._rng.normal(0, 1, 3) * p.localization_position.noise
        )
        rot = b["loc_rot"] + self._rng.normal(0, 1, 3) * p.localization_orientation.noise
        return Localization(stamp, pos, _rotate(raw[lay.loc_quat], rot))
