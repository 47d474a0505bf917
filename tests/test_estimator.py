"""The CoM estimator fuses the LIP prediction with the measured CoM state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fapa.errors import InputError
from fapa.estimator import ComEstimator
from fapa.mpc import LipState

ETA = 3.4
DT = 0.01


def _state(com=(0.1, 0.0, 0.85), vel=(0.2, 0.05, 0.0), zmp=(0.05, -0.02, 0.0)) -> LipState:
    return LipState(np.array(com, float), np.array(vel, float), np.array(zmp, float))


def test_a_unit_gain_takes_the_measurement_as_it_is():
    est = ComEstimator(ETA)
    pred = _state()
    com, vel = np.array([0.2, 0.1, 0.8]), np.array([-0.1, 0.3, 0.02])
    state, held = est.update(pred, com, vel)
    np.testing.assert_allclose(state.com, com)
    np.testing.assert_allclose(state.com_velocity, vel)
    np.testing.assert_allclose(state.zmp, pred.zmp)
    assert not held


def test_each_tick_corrects_a_fraction_gain_of_the_disagreement():
    est = ComEstimator(ETA, gain=0.05)
    pred = _state()
    com = pred.com + np.array([0.002, -0.001, 0.001])
    vel = pred.com_velocity + np.array([0.01, 0.0, -0.02])
    state, held = est.update(pred, com, vel)
    np.testing.assert_allclose(state.com, pred.com + 0.05 * (com - pred.com))
    np.testing.assert_allclose(
        state.com_velocity, pred.com_velocity + 0.05 * (vel - pred.com_velocity)
    )
    np.testing.assert_allclose(state.zmp, pred.zmp)
    assert not held


def test_an_initial_error_dies_out_although_the_lip_diverges():
    """(1 − gain)·e^{ηδ} < 1: the estimate joins the measured LIP motion."""
    est = ComEstimator(ETA, gain=0.05)
    zmp = np.array([0.1, 0.0, 0.0])
    truth = LipState(np.array([0.1, 0.0, 9.81 / ETA**2]), np.zeros(3), zmp)
    estimate = LipState(truth.com + np.array([0.01, -0.005, 0.002]), np.array([0.02, 0, 0]), zmp)
    zmp_velocity = np.array([0.05, 0.0, 0.0])
    for _ in range(400):
        pred = estimate.advanced(ETA, zmp_velocity, DT)
        truth = truth.advanced(ETA, zmp_velocity, DT)
        estimate, _ = est.update(pred, truth.com, truth.com_velocity)
    np.testing.assert_allclose(estimate.com, truth.com, atol=1e-4)
    np.testing.assert_allclose(estimate.com_velocity, truth.com_velocity, atol=1e-3)


def test_a_capture_point_disagreement_beyond_the_threshold_is_taken_in_down_to_it():
    est = ComEstimator(ETA, gain=0.05, reset_threshold=0.02)
    pred = _state()
    com = pred.com.copy()
    vel = pred.com_velocity + np.array([0.2, 0.0, 0.0])  # 59 mm of capture point
    state, held = est.update(pred, com, vel)
    assert held
    gap = est.capture_point_error(state, com, vel)
    assert float(np.linalg.norm(gap[:2])) == pytest.approx(0.02)
    # the estimate lies between prediction and measurement, on the measured side
    assert pred.com_velocity[0] < state.com_velocity[0] < vel[0]


def test_the_threshold_moves_the_estimate_continuously():
    est = ComEstimator(ETA, gain=0.05, reset_threshold=0.02)
    pred = _state()
    just_in = 0.0199 * ETA / 0.95  # the filtered disagreement stays just below 2 cm
    just_out = 0.0201 * ETA / 0.95
    a, held_a = est.update(pred, pred.com, pred.com_velocity + np.array([just_in, 0, 0]))
    b, held_b = est.update(pred, pred.com, pred.com_velocity + np.array([just_out, 0, 0]))
    assert not held_a and held_b
    assert abs(b.com_velocity[0] - a.com_velocity[0]) < 1e-3


def test_the_threshold_leaves_the_vertical_axis_to_the_filter():
    est = ComEstimator(ETA, gain=0.05, reset_threshold=0.02)
    pred = _state()
    vel = pred.com_velocity + np.array([0.0, 0.0, 0.5])
    state, held = est.update(pred, pred.com, vel)
    assert not held
    assert state.com_velocity[2] == pytest.approx(pred.com_velocity[2] + 0.05 * 0.5)


def test_a_measured_external_velocity_change_is_taken_in_full():
    """A push measured through the momentum balance moves the estimate like the template."""
    est = ComEstimator(ETA, gain=0.05, reset_threshold=0.02)
    pred = _state()
    dv = np.array([0.05, -0.02, 0.0])
    state, held = est.update(pred, pred.com, pred.com_velocity + dv, external_velocity_change=dv)
    np.testing.assert_allclose(state.com_velocity, pred.com_velocity + dv)
    np.testing.assert_allclose(state.com, pred.com)
    assert not held


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eta": 0.0}, "eta"),
        ({"eta": ETA, "gain": 0.0}, "gain"),
        ({"eta": ETA, "gain": 1.5}, "gain"),
        ({"eta": ETA, "gain": 0.1, "reset_threshold": -1.0}, "reset_threshold"),
        ({"eta": ETA, "gain": math.nan}, "gain"),
    ],
)
def test_bad_parameters_are_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        ComEstimator(**kwargs)
