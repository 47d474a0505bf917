import numpy as np
import pytest

from fapa.force_difference import ForceDifference, ForceDifferenceGains
from fapa.kinematics import SoleReference, WholeBodyReference

LEFT = SoleReference(np.array([0.0, 0.1, 0.0]))
RIGHT = SoleReference(np.array([0.0, -0.1, 0.0]))


def _ref(support: str = "double") -> WholeBodyReference:
    return WholeBodyReference(np.zeros(3), np.zeros(3), LEFT, RIGHT, support=support)


def test_a_heavier_left_sole_is_raised_and_the_right_lowered_as_much():
    fdc = ForceDifference(ForceDifferenceGains(gain=1e-4, leak=1.0, limit=0.01))
    ref = fdc.update(_ref(), np.array([600.0, 300.0]), 0.5, 0.01)
    # error 300 N against an even split: 1e-4 * 300 * 0.01 = 0.3 mm apart
    assert fdc.dz == pytest.approx(3e-4)
    assert ref.left.position[2] == pytest.approx(1.5e-4)
    assert ref.right.position[2] == pytest.approx(-1.5e-4)
    np.testing.assert_array_equal(ref.left.position[:2], LEFT.position[:2])


def test_the_planned_split_is_the_set_point():
    fdc = ForceDifference(ForceDifferenceGains(gain=1e-4))
    ref = fdc.update(_ref(), np.array([600.0, 300.0]), 2.0 / 3.0, 0.01)  # as planned
    assert fdc.dz == pytest.approx(0.0, abs=1e-12)
    assert ref.left.position[2] == pytest.approx(0.0, abs=1e-12)


def test_single_support_and_a_zero_gain_leave_the_reference_alone():
    fdc = ForceDifference(ForceDifferenceGains(gain=1e-4))
    fdc.update(_ref(), np.array([600.0, 300.0]), 0.5, 0.01)
    ref = fdc.update(_ref("left"), np.array([900.0, 0.0]), 1.0, 0.01)
    assert fdc.dz == 0.0 and ref.left.position[2] == 0.0
    off = ForceDifference(ForceDifferenceGains())
    assert off.update(_ref(), np.array([900.0, 0.0]), 0.5, 0.01).left.position[2] == 0.0


def test_the_difference_is_bounded_and_leaks_back():
    fdc = ForceDifference(ForceDifferenceGains(gain=1e-2, leak=0.1, limit=0.005))
    for _ in range(100):
        fdc.update(_ref(), np.array([900.0, 0.0]), 0.5, 0.01)
    assert fdc.dz == pytest.approx(0.005)
    for _ in range(100):
        fdc.update(_ref(), np.array([450.0, 450.0]), 0.5, 0.01)
    assert abs(fdc.dz) < 0.005 * np.exp(-5.0)
