"""The robot's sensors: MuJoCo <sensor> elements read through noise, bias and latency."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fapa.errors import RobotError
from fapa.robot import GRAVITY, load_robot
from fapa.sim import mjcf
from fapa.sim.sensors import Channel, SensingParams, SensorSuite, sensing_params


@pytest.fixture(scope="module")
def standing():
    """Talos dropped onto flat ground with its servos holding the initial posture."""
    robot = load_robot("talos")
    spec = mjcf.build_spec(robot, [], True, base_position=(0.0, 0.0, 1.08))
    model = mjcf.compile_model(spec, robot.name)
    data = mujoco.MjData(model)
    data.ctrl[:] = data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]]
    for _ in range(300):
        mujoco.mj_step(model, data)
    return model, data


def _suite(model, data, params, seed=0):
    suite = SensorSuite(model, params, 0.01, seed)
    for _ in range(20):
        mujoco.mj_step(model, data)
        suite.sample(data)
    return suite


def test_the_model_has_the_robots_sensors(standing):
    model, _ = standing
    names = {model.sensor(i).name for i in range(model.nsensor)}
    assert {"imu_gyro", "imu_acc", "imu_quat", "loc_pos", "loc_quat"} <= names
    assert {"left_ft_force", "left_ft_torque", "right_ft_force", "right_ft_torque"} <= names
    assert sum(n.startswith("q:") for n in names) == model.nu
    # nothing gives the base's linear velocity or the CoM
    kinds = {int(model.sensor_type[i]) for i in range(model.nsensor)}
    assert int(mujoco.mjtSensor.mjSENS_FRAMELINVEL) not in kinds
    assert int(mujoco.mjtSensor.mjSENS_SUBTREECOM) not in kinds


def test_ideal_sensors_read_the_physics(standing):
    model, data = standing
    r = _suite(model, data, SensingParams()).read(float(data.time))
    weight = float(np.sum(model.body_mass)) * GRAVITY
    # the two ankle sensors carry the robot's weight; the IMU feels gravity upward
    assert r.wrenches[:, 2].sum() == pytest.approx(weight, rel=0.02)
    assert np.linalg.norm(r.accelerometer) == pytest.approx(GRAVITY, rel=0.02)
    assert np.linalg.norm(r.gyro) < 0.05
    assert r.localization is not None
    np.testing.assert_allclose(r.localization.position, data.qpos[:3], atol=2e-3)


def test_noise_bias_and_latency_follow_the_model(standing):
    model, data = standing
    noisy = SensingParams(
        encoder_position=Channel(noise=1e-3, bias=0.0, latency=0.004),
        force=Channel(noise=0.0, bias=5.0),
    )
    ideal = _suite(model, data, SensingParams()).read(float(data.time))
    suite = _suite(model, data, noisy, seed=1)
    reads = [suite.read(float(data.time)) for _ in range(200)]
    q = np.array([r.q for r in reads])
    # white noise of the stated σ around the reading (the robot stands still)
    assert np.std(q - q.mean(axis=0), axis=0).mean() == pytest.approx(1e-3, rel=0.15)
    # a force bias shifts the normal forces by a constant drawn per run
    f = np.array([r.wrenches[:, :3] for r in reads])
    assert np.ptp(f, axis=0).max() < 1e-9
    assert np.abs(f[0] - ideal.wrenches[:, :3]).max() > 0.5
    # another seed draws another bias
    other = _suite(model, data, noisy, seed=2).read(float(data.time))
    assert np.abs(other.wrenches[:, :3] - reads[0].wrenches[:, :3]).max() > 0.1


def test_localization_comes_at_its_rate_with_its_latency(standing):
    model, data = standing
    params = SensingParams(localization_position=Channel(latency=0.02), localization_rate=50.0)
    suite = SensorSuite(model, params, 0.01)
    for _ in range(20):  # fill the latency buffer
        mujoco.mj_step(model, data)
        suite.sample(data)
    samples = []
    for _ in range(10):
        for _ in range(5):
            mujoco.mj_step(model, data)
            suite.sample(data)
        r = suite.read(float(data.time))
        if r.localization is not None:
            samples.append((float(data.time), r.localization.stamp))
    assert len(samples) == 5  # 50 Hz over 0.1 s of 10 ms ticks
    for t, stamp in samples:
        assert t - stamp == pytest.approx(0.022, abs=1e-9)  # latency + the step's own delay


def test_the_talos_sensing_table_parses_and_bad_tables_name_the_field():
    robot = load_robot("talos")
    p = sensing_params(robot.extra, robot.name)
    assert p.force.noise > 0 and p.localization_rate <= 100.0
    assert p.ideal().force.noise == 0 and p.ideal().localization_position.latency > 0
    for table, match in (
        ({"gyroscope": {"noise": 1}}, "unknown sensing entry 'gyroscope'"),
        ({"gyro": {"noise": -1}}, "gyro.noise"),
        ({"gyro": {"sigma": 1}}, "unknown field 'sigma'"),
        ({"localization_rate": 500}, "localization_rate"),
    ):
        with pytest.raises(RobotError, match=match):
            sensing_params({"sensing": table}, "talos")
