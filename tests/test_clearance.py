"""The swing sole waits for clearance before it moves over higher terrain."""

from __future__ import annotations

import numpy as np

from fapa.sim.clearance import SwingClearance
from fapa.swing import SwingState
from fapa.world import Block

RISER_X = 0.125  # the step up starts 2 cm in front of the toe (sole 0.21 m long)
STAIR = (Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(RISER_X + 0.5, 0.0, 1.0, 1.0, 0.05))


def _swing(blocks, target, duration=0.6, height=0.05, dt=0.01):
    """(swing reference, filtered sole reference) per tick of one swing.

    The reference moves horizontally and vertically at once: a quintic blend
    q(s) from the lift-off to the target, plus a bump 16 s² (1 − s)² whose apex
    is ``height`` above the higher end.
    """

    p0, p1 = np.array([0.0, -0.1, 0.0]), np.asarray(target, dtype=float)
    clearance = SwingClearance(blocks, 0.21, 0.13)
    clearance.start(SwingState.at_rest(p0, 0.0))
    bump = height + 0.5 * abs(p1[2] - p0[2])
    out = []
    n = round(duration / dt)
    for k in range(1, n + 1):
        s = k / n
        q, dq = 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4
        b, db = 16 * s**2 * (1 - s) ** 2, 32 * s * (1 - s) ** 2 - 32 * s**2 * (1 - s)
        pos = p0 + q * (p1 - p0)
        vel = dq * (p1 - p0) / duration
        pos[2] += bump * b
        vel[2] += bump * db / duration
        ref = SwingState(pos, vel, np.zeros(3), 0.0)
        out.append((ref, clearance.step(ref)))
    return out, clearance


def test_on_flat_ground_the_swing_reference_passes_unchanged():
    out, clearance = _swing((Block(0.0, 0.0, 3.0, 3.0, 0.0),), [0.5, -0.1, 0.0])
    for ref, sole in out:
        np.testing.assert_allclose(sole.position, ref.position)
        np.testing.assert_allclose(sole.velocity, ref.velocity)
    assert clearance.held_ticks == 0


def test_the_sole_rises_above_a_riser_before_it_moves_over_it():
    out, clearance = _swing(STAIR, [0.5, -0.1, 0.05])
    assert clearance.held_ticks > 0
    for _, sole in out:
        toe = sole.position[0] + 0.105
        if toe > RISER_X:  # over the higher block: the sole is above it
            assert sole.position[2] >= 0.05 - 1e-9
    # the gait generator's own reference would have hit the riser
    assert any(r.position[0] + 0.105 > RISER_X and r.position[2] < 0.05 for r, _ in out)
    # and the filtered sole lands where the reference does, on time
    final_ref, final = out[-1]
    np.testing.assert_allclose(final.position, final_ref.position, atol=1e-3)
    assert float(np.linalg.norm(final.velocity)) < 0.05


def test_a_lift_before_the_step_up_adds_no_lag():
    """The reference rises in place first (as :func:`fapa.swing.swing_step` does going
    up), the sole held from the start because its grown footprint already reaches the
    riser: once the reference is high enough to move on, the sole moves with it."""
    riser = 0.115  # toe at 0.105, within the 0.015 m margin of the riser
    stair = (Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(riser + 0.5, 0.0, 1.0, 1.0, 0.05))
    clearance = SwingClearance(stair, 0.21, 0.13)
    p0 = np.array([0.0, -0.1, 0.0])
    clearance.start(SwingState.at_rest(p0, 0.0))
    n, lift = 60, 20
    moved = []
    for k in range(1, n + 1):
        z = 0.08 * min(k / lift, 1.0)  # rises in place, then stays high
        u = max(k - lift, 0) / (n - lift)
        x = 0.5 * (10 * u**3 - 15 * u**4 + 6 * u**5)
        ref = SwingState(np.array([x, -0.1, z]), np.zeros(3), np.zeros(3), 0.0)
        sole = clearance.step(ref)
        if k > lift:
            moved.append((x, float(sole.position[0])))
    assert clearance.held_ticks > 0  # it was held while low
    for x_ref, x_sole in moved:
        assert x_sole == x_ref  # and follows the reference as soon as that moves
