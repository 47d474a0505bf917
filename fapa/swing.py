"""Swing-foot trajectories.

The swing foot travels from the footstep it lifts off to its target footstep
during a single support. Horizontally (x, y and yaw) it follows a quintic that
is re-planned every tick from the current reference (position, velocity,
acceleration) to the target with zero end velocity and acceleration, so a
target moved by FAPA during the swing bends the path without a jump. The
height follows a smooth bump whose apex is ``swing_height`` above the higher
end point. When the swing goes up, the sole first rises for a ``lift``
fraction of the single support (default :data:`LIFT_FRACTION`, a robot's
``[gait] swing_lift``), then moves: lifting off close to the riser of a higher
footstep, the toe would otherwise strike it. When it goes down, it mirrors
that: the horizontal motion ends that fraction before touchdown and the sole
then descends, so the heel clears the edge it steps down from. With ``lift``
0 the sole moves at once and the terrain clearance of the full-body plant
(:mod:`fapa.sim.clearance`) alone keeps the toe off a riser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapa.plan import Plan

LIFT_FRACTION = 0.25
"""Fraction of a height-changing swing spent rising before moving horizontally [-]."""


@dataclass(frozen=True)
class SwingState:
    """Swing-foot reference: pose and its derivatives.

    Attributes:
        position: (3,) sole centre [m].
        velocity: (3,) [m/s].
        acceleration: (3,) [m/s²].
        yaw: [rad].
        yaw_rate: [rad/s].
        yaw_acceleration: [rad/s²].
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float
    yaw_rate: float = 0.0
    yaw_acceleration: float = 0.0

    @classmethod
    def at_rest(cls, position: np.ndarray, yaw: float) -> SwingState:
        """A foot standing still."""
        return cls(np.array(position, dtype=float), np.zeros(3), np.zeros(3), float(yaw))


def _quintic_step(
    p: float, v: float, a: float, target: float, remaining: float, dt: float
) -> tuple[float, float, float]:
    """Advance by dt along the quintic from (p, v, a) to (target, 0, 0) in ``remaining`` s.

    One coordinate, in floats: the swing's three quintics (x, y, yaw) cost a
    few dozen float operations each instead of as many NumPy calls.
    """
    if remaining <= dt + 1e-12:
        return target, 0.0, 0.0
    T = remaining
    # x(τ) = c0 + c1 τ + c2 τ² + c3 τ³ + c4 τ⁴ + c5 τ⁵ with x(T) = target, ẋ(T) = ẍ(T) = 0
    # (closed form of the 3×3 end-condition system).
    c0, c1, c2 = p, v, 0.5 * a
    d = target - p - v * T - 0.5 * a * T**2
    dv = -v - a * T
    da = -a
    c3 = (10.0 * d - 4.0 * dv * T + 0.5 * da * T**2) / T**3
    c4 = (-15.0 * d + 7.0 * dv * T - da * T**2) / T**4
    c5 = (6.0 * d - 3.0 * dv * T + 0.5 * da * T**2) / T**5
    s = dt
    pos = c0 + c1 * s + c2 * s**2 + c3 * s**3 + c4 * s**4 + c5 * s**5
    vel = c1 + 2 * c2 * s + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4
    acc = 2 * c2 + 6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3
    return pos, vel, acc


def vertical_profile(
    z0: float, z1: float, height: float, s: float, duration: float
) -> tuple[float, float, float]:
    """Height, vertical velocity and acceleration at phase s ∈ [0, 1] of a swing.

    z(s) = z0 + (z1 − z0) q(s) + H b(s) with the quintic blend q and the bump
    b(s) = 16 s² (1 − s)²; H puts the apex ``height`` above max(z0, z1).
    """
    s = min(max(s, 0.0), 1.0)
    big_h = height + 0.5 * abs(z1 - z0)
    q = 10 * s**3 - 15 * s**4 + 6 * s**5
    dq = 30 * s**2 - 60 * s**3 + 30 * s**4
    ddq = 60 * s - 180 * s**2 + 120 * s**3
    b = 16 * s**2 * (1 - s) ** 2
    db = 32 * s * (1 - s) ** 2 - 32 * s**2 * (1 - s)
    ddb = 32 * (1 - s) ** 2 - 128 * s * (1 - s) + 32 * s**2
    t = max(duration, 1e-9)
    z = z0 + (z1 - z0) * q + big_h * b
    vz = ((z1 - z0) * dq + big_h * db) / t
    az = ((z1 - z0) * ddq + big_h * ddb) / t**2
    return z, vz, az


def swing_step(
    current: SwingState,
    lift_off_z: float,
    target: np.ndarray,
    target_yaw: float,
    height: float,
    elapsed: float,
    duration: float,
    dt: float,
    lift: float = LIFT_FRACTION,
) -> SwingState:
    """The swing reference one tick ``dt`` later.

    Args:
        current: reference at the current tick.
        lift_off_z: height of the footstep the swing started from [m].
        target: (3,) landing footstep centre [m].
        target_yaw: landing yaw [rad].
        height: apex height above the higher end point [m].
        elapsed: time since the swing started, at the current tick [s].
        duration: single support duration T_ss [s].
        dt: tick [s].
        lift: fraction of a height-changing swing spent rising (going up) or
            descending (going down) without moving horizontally [-].
    """
    remaining = duration - elapsed
    s = (elapsed + dt) / max(duration, 1e-9)
    z, vz, accz = vertical_profile(lift_off_z, float(target[2]), height, s, duration)
    if float(target[2]) > lift_off_z + 1e-6 and s <= lift:
        return SwingState(
            position=np.array([current.position[0], current.position[1], z]),
            velocity=np.array([0.0, 0.0, vz]),
            acceleration=np.array([0.0, 0.0, accz]),
            yaw=current.yaw,
        )
    if float(target[2]) < lift_off_z - 1e-6:
        remaining -= lift * duration  # arrive above the target, then descend
    p, v, a = current.position.tolist(), current.velocity.tolist(), current.acceleration.tolist()
    x, vx, ax = _quintic_step(p[0], v[0], a[0], float(target[0]), remaining, dt)
    y, vy, ay = _quintic_step(p[1], v[1], a[1], float(target[1]), remaining, dt)
    yaw, wz, az = _quintic_step(
        current.yaw,
        current.yaw_rate,
        current.yaw_acceleration,
        float(target_yaw),
        remaining,
        dt,
    )
    return SwingState(
        position=np.array([x, y, z]),
        velocity=np.array([vx, vy, vz]),
        acceleration=np.array([ax, ay, accz]),
        yaw=yaw,
        yaw_rate=wz,
        yaw_acceleration=az,
    )


class FootReferences:
    """The two sole references of a walk, tick by tick: the swing sole by :func:`swing_step`.

    Args:
        plan: the plan at the start (its first two footsteps are the initial soles).
        swing_height: apex of the swing above the higher end point [m].
        lift: see :func:`swing_step`.
    """

    def __init__(self, plan: Plan, swing_height: float, lift: float = LIFT_FRACTION) -> None:
        self.swing_height = swing_height
        self.lift = lift
        self.feet = {f.side: SwingState.at_rest(f.position, f.theta) for f in plan.steps[:2]}
        self._from_z = 0.0

    def update(self, plan: Plan, t: float, dt: float) -> str:
        """Move the references to time ``t`` [s] on ``plan``; the support then (or "double")."""
        phase = plan.phase_at(t)
        j = phase.step
        if phase.in_double_support or j >= len(plan.steps) - 1:
            for f in (plan.steps[j - 1], plan.steps[j]):
                self.feet[f.side] = SwingState.at_rest(f.position, f.theta)
            return "double"
        support, lift, target = plan.steps[j], plan.steps[j - 1], plan.steps[j + 1]
        elapsed = phase.t_in_phase - dt
        if elapsed < 1e-9:
            self.feet[lift.side] = SwingState.at_rest(lift.position, lift.theta)
            self._from_z = lift.z
        self.feet[lift.side] = swing_step(
            self.feet[lift.side],
            self._from_z,
            target.position,
            target.theta,
            self.swing_height,
            max(elapsed, 0.0),
            support.t_ss,
            dt,
            self.lift,
        )
        self.feet[support.side] = SwingState.at_rest(support.position, support.theta)
        return support.side
