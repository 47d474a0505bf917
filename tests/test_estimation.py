"""The estimator: from the sensors only, it tracks the simulation's truth within stated bounds."""

from __future__ import annotations

import numpy as np

from fapa.estimation.contact import ContactDetector
from fapa.estimation.filters import AxisKalman, constant_acceleration, with_disturbance
from fapa.kinematics import SoleReference, WholeBodyReference
from fapa.run import RunConfig, run
from fapa.sim.fullbody import FullBodyPlant

LEFT = SoleReference(np.array([0.0, 0.1, 0.0]))
RIGHT = SoleReference(np.array([0.0, -0.1, 0.0]))
DT = 0.01


def test_contact_has_hysteresis():
    det = ContactDetector(on=100.0, off=30.0, state=[False, True])
    assert det.update(np.array([80.0, 40.0])) == (False, True)
    assert det.update(np.array([120.0, 20.0])) == (True, False)
    assert det.update(np.array([50.0, 80.0])) == (True, False)


def test_the_kalman_filter_tracks_a_constant_acceleration_from_noisy_positions():
    rng = np.random.default_rng(0)
    F, Q = constant_acceleration(DT, 0.01)
    kf = AxisKalman(F, Q, np.diag([1.0, 1.0]))
    acc = np.array([0.3, -0.2, 0.1])
    p, v = np.zeros(3), np.array([0.1, 0.0, 0.0])
    for _ in range(300):
        p, v = p + v * DT + 0.5 * acc * DT**2, v + acc * DT
        kf.predict(np.vstack([0.5 * DT * DT * acc, DT * acc]))
        kf.update(0, p + rng.normal(0, 0.002, 3), 0.002**2)
    np.testing.assert_allclose(kf.x[1], v, atol=0.01)


def test_an_unknown_constant_acceleration_is_identified():
    F, Q = with_disturbance(DT, 0.01, 1.0)
    kf = AxisKalman(F, Q, np.diag([1e-6, 1e-4, 1.0]))
    d = np.array([0.5, 0.0, -0.2])
    p, v = np.zeros(3), np.zeros(3)
    for _ in range(300):
        p, v = p + v * DT + 0.5 * d * DT**2, v + d * DT
        kf.predict()
        kf.update(0, p, 1e-6)
    np.testing.assert_allclose(kf.x[2], d, atol=0.02)


def _stood(talos, seed: int, ticks: int) -> FullBodyPlant:
    """Talos standing still on its noisy sensors for ``ticks`` control ticks."""
    plant = FullBodyPlant(talos, LEFT, RIGHT, sensing="noisy", seed=seed)
    com0 = plant.true_com()[0]
    ref = WholeBodyReference(com=com0, com_velocity=np.zeros(3), left=LEFT, right=RIGHT)
    for _ in range(ticks):
        plant.step(ref, DT)
    return plant


def test_standing_still_the_estimate_matches_the_truth(talos):
    plant = _stood(talos, seed=3, ticks=100)
    c, v = plant.true_com()
    ce, ve = plant.measured_com()
    assert np.linalg.norm(ce - c) < 0.004  # encoder and IMU biases: a few mm
    assert np.linalg.norm(ve - v) < 0.02
    assert plant.estimate.contacts == (True, True)


def test_on_a_short_noisy_walk_the_estimate_tracks_the_truth():
    s = run(RunConfig(scene="empty", plant="talos", duration=4.0, sensing="noisy")).summary
    assert s["outcome"] == "completed", s["reason"]
    est = s["estimation"]
    assert est["sensing"] == "noisy"
    assert est["capture_point_m"]["p95"] < 0.006
    assert est["com_m"]["p95"] < 0.004
    assert est["com_velocity_mps"]["p95"] < 0.04
    # touchdowns sensed by the ankle force/torque sensors, one per planned step begun
    assert s["steps_taken"] >= 2


# fields of the simulation a robot cannot measure: the controller must never read them
_FORBIDDEN = (
    "qpos",
    "qvel",
    "qacc",
    "cfrc_ext",
    "cfrc_int",
    "xfrc_applied",
    "xpos",
    "xquat",
    "xipos",
    "ximat",
    "xmat",
    "subtree_com",
    "cvel",
    "site_xpos",
    "site_xmat",
    "sensordata",
    "qfrc_constraint",
    "efc_force",
)


def _corrupting(plant: FullBodyPlant):
    control = plant.control

    def corrupted(ref, dt):
        data = plant.data
        saved = {name: getattr(data, name).copy() for name in _FORBIDDEN}
        for name in _FORBIDDEN:
            getattr(data, name)[...] = 1e6
        for c in data.contact:
            c.pos[:] = 1e6
        try:
            return control(ref, dt)
        finally:
            for name, value in saved.items():
                getattr(data, name)[...] = value

    plant.control = corrupted  # type: ignore[method-assign]  # wraps this plant's control only


def test_the_controller_reads_the_sensors_only(talos):
    """Garbage in every simulator field between physics and control changes no command."""
    a = FullBodyPlant(talos, LEFT, RIGHT, sensing="noisy", seed=7)
    b = FullBodyPlant(talos, LEFT, RIGHT, sensing="noisy", seed=7)
    _corrupting(b)
    com0 = a.true_com()[0]
    for k in range(60):
        shift = np.array([0.0, 0.03 * np.sin(k * DT * 3.0), 0.0])
        ref = WholeBodyReference(com=com0 + shift, com_velocity=np.zeros(3), left=LEFT, right=RIGHT)
        a.step(ref, DT)
        b.step(ref, DT)
        np.testing.assert_array_equal(a.data.ctrl, b.data.ctrl)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    assert np.abs(a.data.qpos[:3] - b.data.qpos[:3]).max() == 0.0


def test_a_sole_rocking_about_its_centre_of_pressure_gives_its_pivot_at_rest():
    from fapa.estimation.estimator import _pivot_velocities
    from fapa.estimation.kinematics import BodyKinematics

    omega = np.array([[0.0, 0.4, 0.0], [0.3, 0.0, 0.0]])  # rocking about y (left), x (right)
    cop = np.array([[0.06, 0.0, 0.0], [0.0, -0.03, 0.0]])  # where each sole presses [m]
    # each sole turns about its point under the CoP: its centre moves by −ω × r
    centre_vel = -np.cross(omega, cop)
    body = BodyKinematics(
        soles=np.zeros((2, 3)),
        sole_velocities=centre_vel,
        sole_rotations=np.stack([np.eye(3), np.eye(3)]),
        sole_angular_velocities=omega,
        com=np.zeros(3),
        com_velocity=np.zeros(3),
    )
    fz = 400.0
    wrenches = np.zeros((2, 6))
    wrenches[:, 2] = fz
    wrenches[:, 3] = cop[:, 1] * fz  # τx = y f_z
    wrenches[:, 4] = -cop[:, 0] * fz  # τy = −x f_z
    half = np.array([0.11, 0.065])
    pivots = _pivot_velocities(body, wrenches, np.zeros((2, 3)), half)
    np.testing.assert_allclose(pivots, 0.0, atol=1e-12)
    # an unloaded sole keeps its centre's velocity
    wrenches[1] = 0.0
    pivots = _pivot_velocities(body, wrenches, np.zeros((2, 3)), half)
    np.testing.assert_allclose(pivots[1], centre_vel[1])


def test_the_localization_meets_the_history_entry_nearest_its_stamp(talos):
    plant = FullBodyPlant(talos, LEFT, RIGHT, sensing="noisy", seed=0)
    est = plant.estimator
    history = est._history
    rng = np.random.default_rng(1)
    for stamp in rng.uniform(history[0][0] - 0.05, history[-1][0] + 0.05, 200):
        expected = min(history, key=lambda h: abs(h[0] - stamp))  # the older of two as near
        assert est._nearest(float(stamp)) is expected
    for h in list(history)[::7]:  # stamps on the entries and halfway between
        assert est._nearest(h[0]) is h
        expected = min(history, key=lambda e: abs(e[0] - (h[0] + 0.5 * DT)))
        assert est._nearest(h[0] + 0.5 * DT) is expected


def test_leveling_finds_the_imus_tilt_error_from_two_flat_soles(talos):
    plant = _stood(talos, seed=4, ticks=150)
    bias = plant.sensors._bias["orientation"][:2]  # the truth, read to score the estimate
    assert np.linalg.norm(bias) > 3e-3  # this seed draws a tilt of more than 3 mrad
    assert np.linalg.norm(plant.estimator.tilt - bias) < 1e-3


def test_the_imus_tilt_error_is_removed_at_the_first_reading(talos):
    # seed 23 draws 6.9 mrad of tilt: leveled only at the 0.5 s time constant, the
    # estimated frame was still 6 mrad off when the walk started, IS-MPC was infeasible
    # from t = 0.02 s on and Talos fell on `stairs` at 2.3 s with no push
    plant = FullBodyPlant(talos, LEFT, RIGHT, sensing="noisy", seed=23)
    bias = plant.sensors._bias["orientation"][:2]  # the truth, read to score the estimate
    assert np.linalg.norm(bias) > 6e-3
    # what is left is the encoders' bias, seen through both legs
    assert np.linalg.norm(plant.estimator.tilt - bias) < 1.5e-3


def test_an_imu_tilt_within_its_accuracy_does_not_topple_the_first_steps():
    # seed 4 draws 3.5 mrad of roll error: without leveling and the force difference
    # control the stiff ankles pressed both soles onto an edge and Talos fell at 2.3 s
    s = run(RunConfig(scene="empty", plant="talos", adapt="none", pushes=(), seed=4, duration=4.0))
    assert s.summary["outcome"] == "completed"
    assert s.summary["steps_taken"] >= 3


def test_encoder_latency_is_compensated_on_a_step_down():
    # a swing sole descending a step at 0.45 m/s is 0.9 mm lower than 2 ms old encoders
    # say: uncompensated, it met the lower steps earlier and faster, and on this
    # generated world Talos fell at 13 s
    s = run(RunConfig(scene="world:stairs-down:0", plant="talos", adapt="f-fapa", pushes=()))
    assert s.summary["outcome"] == "completed", s.summary["reason"]
    assert s.summary["estimation"]["capture_point_m"]["p95"] < 0.01  # 0.025 as it fell
