"""The stabilizer's reference pendulum: pulled toward the estimate, bounded, pushed at once."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fapa.errors import InputError, RobotError
from fapa.mpc import LipState
from fapa.stabilizer import (
    DcmStabilizer,
    Passthrough,
    StabilizerGains,
    gait_state,
    stabilizer_gains,
)

ETA = 3.4
DT = 0.01
NO_PUSH = np.zeros(3)


def _state(com=(0.1, 0.0, 0.85), vel=(0.2, 0.05, 0.0), zmp=(0.05, -0.02, 0.0)) -> LipState:
    return LipState(np.array(com, float), np.array(vel, float), np.array(zmp, float))


def _stab(gain: float = 5.0, bound: float = 0.02, push: float = 0.02) -> DcmStabilizer:
    return DcmStabilizer(ETA, StabilizerGains(gain, bound, push), DT)


def _capture_gap(ref: LipState, com: np.ndarray, vel: np.ndarray) -> float:
    return float(np.linalg.norm((ref.com - com)[:2] + (ref.com_velocity - vel)[:2] / ETA))


def test_the_template_reference_is_the_state_itself():
    pred = _state()
    com, vel = np.array([0.2, 0.1, 0.8]), np.array([-0.1, 0.3, 0.02])
    ref = Passthrough().reference(pred, com, vel, NO_PUSH)
    np.testing.assert_allclose(ref.com, com)
    np.testing.assert_allclose(ref.com_velocity, vel)
    np.testing.assert_allclose(ref.zmp, pred.zmp)


def test_each_tick_corrects_gain_times_dt_of_the_horizontal_disagreement():
    pred = _state()
    com = pred.com + np.array([0.002, -0.001, 0.001])
    vel = pred.com_velocity + np.array([0.01, 0.0, -0.02])
    ref = _stab().reference(pred, com, vel, NO_PUSH)
    g = np.array([0.05, 0.05, 0.0])
    np.testing.assert_allclose(ref.com, pred.com + g * (com - pred.com))
    np.testing.assert_allclose(ref.com_velocity, pred.com_velocity + g * (vel - pred.com_velocity))
    np.testing.assert_allclose(ref.zmp, pred.zmp)


def test_an_initial_error_dies_out_although_the_lip_diverges():
    """(1 − gain δ)·e^{ηδ} < 1: the reference joins the estimated LIP motion."""
    stab = _stab()
    zmp = np.array([0.1, 0.0, 0.0])
    truth = LipState(np.array([0.1, 0.0, 9.81 / ETA**2]), np.zeros(3), zmp)
    ref = LipState(truth.com + np.array([0.01, -0.005, 0.0]), np.array([0.02, 0, 0]), zmp)
    zmp_velocity = np.array([0.05, 0.0, 0.0])
    for _ in range(400):
        pred = ref.advanced(ETA, zmp_velocity, DT)
        truth = truth.advanced(ETA, zmp_velocity, DT)
        ref = stab.reference(pred, truth.com, truth.com_velocity, NO_PUSH)
    np.testing.assert_allclose(ref.com, truth.com, atol=1e-4)
    np.testing.assert_allclose(ref.com_velocity, truth.com_velocity, atol=1e-3)


def test_a_capture_point_disagreement_beyond_the_bound_is_taken_in_down_to_it():
    pred = _state()
    com = pred.com.copy()
    vel = pred.com_velocity + np.array([0.2, 0.0, 0.0])  # 59 mm of capture point
    ref = _stab().reference(pred, com, vel, NO_PUSH)
    assert _capture_gap(ref, com, vel) == pytest.approx(0.02)
    # the reference lies between prediction and estimate, on the estimate's side
    assert pred.com_velocity[0] < ref.com_velocity[0] < vel[0]


def test_the_bound_moves_the_reference_continuously():
    stab, pred = _stab(), _state()
    just_in = 0.0199 * ETA / 0.95  # the corrected disagreement stays just below 2 cm
    just_out = 0.0201 * ETA / 0.95
    a = stab.reference(pred, pred.com, pred.com_velocity + np.array([just_in, 0, 0]), NO_PUSH)
    b = stab.reference(pred, pred.com, pred.com_velocity + np.array([just_out, 0, 0]), NO_PUSH)
    assert _capture_gap(a, pred.com, pred.com_velocity + np.array([just_in, 0, 0])) < 0.02
    assert abs(b.com_velocity[0] - a.com_velocity[0]) < 1e-3


def test_the_vertical_axis_is_left_to_the_reference():
    pred = _state()
    vel = pred.com_velocity + np.array([0.0, 0.0, 0.5])
    ref = _stab().reference(pred, pred.com + np.array([0, 0, 0.01]), vel, NO_PUSH)
    assert ref.com_velocity[2] == pytest.approx(pred.com_velocity[2])
    assert ref.com[2] == pytest.approx(pred.com[2])


def test_a_push_above_the_threshold_is_taken_in_full_and_one_below_is_not():
    stab, pred = _stab(), _state()
    dv = np.array([0.05, -0.02, 0.0])
    ref = stab.reference(pred, pred.com, pred.com_velocity + dv, dv)
    np.testing.assert_allclose(ref.com_velocity, pred.com_velocity + dv)
    np.testing.assert_allclose(ref.com, pred.com)
    small = np.array([0.01, 0.0, 0.0])
    ref = stab.reference(pred, pred.com, pred.com_velocity, small)
    np.testing.assert_allclose(ref.com_velocity, pred.com_velocity)


def test_the_gait_state_is_the_estimate_horizontally_and_the_reference_vertically():
    ref = _state()
    com, vel = np.array([0.3, 0.2, 0.7]), np.array([0.1, -0.1, 0.4])
    s = gait_state(com, vel, ref)
    np.testing.assert_allclose(s.com, [0.3, 0.2, ref.com[2]])
    np.testing.assert_allclose(s.com_velocity, [0.1, -0.1, ref.com_velocity[2]])
    np.testing.assert_allclose(s.zmp, ref.zmp)


@pytest.mark.parametrize(
    ("eta", "gain", "match"),
    [(0.0, 5.0, "eta"), (ETA, 200.0, "dcm_gain")],
)
def test_bad_parameters_are_refused(eta, gain, match):
    with pytest.raises(InputError, match=match):
        DcmStabilizer(eta, StabilizerGains(dcm_gain=gain), DT)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"dcm_gain": -1.0}, "dcm_gain"),
        ({"dcm_bound": math.nan}, "dcm_bound"),
        ({"push_threshold": "x"}, "push_threshold"),
        ({"gain": 0.05}, "unknown field 'gain'"),
    ],
)
def test_bad_robot_tables_name_the_field(table, match):
    with pytest.raises(RobotError, match=match):
        stabilizer_gains({"stabilizer": table}, "talos")


@pytest.mark.parametrize("share", [0.0, 0.25, 1.0])
def test_the_dcm_gait_state_is_the_reference_moved_its_estimate_share_to_the_estimate(share):
    ref = _state()
    com, vel = np.array([0.3, 0.2, 0.7]), np.array([0.1, -0.1, 0.4])
    stab = DcmStabilizer(ETA, StabilizerGains(estimate_share=share), DT)
    s = stab.gait_state(com, vel, ref)
    np.testing.assert_allclose(s.com[:2], ref.com[:2] + share * (com - ref.com)[:2])
    np.testing.assert_allclose(
        s.com_velocity[:2], (ref.com_velocity + share * (vel - ref.com_velocity))[:2]
    )
    assert s.com[2] == ref.com[2] and s.com_velocity[2] == ref.com_velocity[2]
    default = DcmStabilizer(ETA, StabilizerGains(), DT).gait_state(com, vel, ref)
    np.testing.assert_array_equal(default.com, gait_state(com, vel, ref).com)  # the estimate


def test_the_estimate_share_is_read_in_zero_to_one():
    assert stabilizer_gains({"stabilizer": {"estimate_share": 0}}, "g1").estimate_share == 0.0
    assert stabilizer_gains({}, "talos").estimate_share == 1.0
    for bad in (-0.1, 1.5, "x", True):
        with pytest.raises(RobotError, match=r"estimate_share: expected a number in \[0, 1\]"):
            stabilizer_gains({"stabilizer": {"estimate_share": bad}}, "g1")
