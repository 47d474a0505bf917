import numpy as np
import pytest

from fapa.swing import SwingState, swing_step, vertical_profile


def _fly(target, duration=0.6, dt=0.01, retarget=None):
    s = SwingState.at_rest(np.array([0.0, 0.1, 0.0]), 0.0)
    out = [s]
    for k in range(round(duration / dt)):
        tgt = target if retarget is None or k < retarget[0] else retarget[1]
        s = swing_step(s, 0.0, tgt, 0.3, 0.05, k * dt, duration, dt)
        out.append(s)
    return out


def test_the_swing_foot_lands_on_its_target_at_rest():
    traj = _fly(np.array([0.5, 0.1, 0.06]))
    end = traj[-1]
    np.testing.assert_allclose(end.position, [0.5, 0.1, 0.06], atol=1e-9)
    np.testing.assert_allclose(end.velocity, 0.0, atol=1e-9)
    assert abs(end.yaw - 0.3) < 1e-9


def test_the_apex_is_the_swing_height_above_the_higher_end():
    z = [vertical_profile(0.0, 0.06, 0.05, s, 0.6)[0] for s in np.linspace(0, 1, 1001)]
    assert abs(max(z) - 0.11) < 0.01
    assert min(z) >= -1e-12


def test_a_target_moved_mid_swing_bends_the_path_without_a_jump():
    traj = _fly(np.array([0.5, 0.1, 0.0]), retarget=(30, np.array([0.3, 0.2, 0.0])))
    pos = np.array([s.position for s in traj])
    steps = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    assert steps.max() < 0.03  # no jump larger than a normal 10 ms advance
    np.testing.assert_allclose(pos[-1], [0.3, 0.2, 0.0], atol=1e-9)


def test_stepping_down_the_sole_arrives_above_the_target_before_it_descends():
    s = SwingState.at_rest(np.array([0.0, 0.1, 0.15]), 0.0)
    duration, dt = 0.6, 0.01
    for k in range(round(duration / dt)):
        s = swing_step(s, 0.15, np.array([0.5, 0.1, 0.10]), 0.0, 0.05, k * dt, duration, dt)
        if s.position[2] < 0.15:
            # below the height it left from, it is already over the lower footstep
            assert s.position[0] == pytest.approx(0.5, abs=1e-9)
    np.testing.assert_allclose(s.position, [0.5, 0.1, 0.10], atol=1e-9)


@pytest.mark.parametrize("lift", [0.0, 0.25])
def test_stepping_up_the_sole_moves_horizontally_after_the_lift_fraction(lift):
    s = SwingState.at_rest(np.array([0.0, 0.1, 0.0]), 0.0)
    duration, dt = 0.6, 0.01
    first_move = None
    for k in range(round(duration / dt)):
        s = swing_step(s, 0.0, np.array([0.5, 0.1, 0.06]), 0.0, 0.05, k * dt, duration, dt, lift)
        if first_move is None and s.position[0] > 1e-9:
            first_move = (k + 1) * dt
    assert first_move == pytest.approx(lift * duration + dt, abs=dt + 1e-9)
    np.testing.assert_allclose(s.position, [0.5, 0.1, 0.06], atol=1e-9)
