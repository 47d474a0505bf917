"""Stabilizer between IS-MPC and the kinematic controller: the reference pendulum the body tracks.

IS-MPC and FAPA run on the estimated CoM state by default
(:meth:`Stabilizer.gait_state`). The
kinematic controller of a position-controlled robot cannot be handed that
estimate as its CoM reference: the commanded CoM velocity would then be the
measured one plus the MPC's correction, a unit-gain loop through the lag of
the servos, and Talos fell within 2 s that way even with ideal sensors.
It tracks a reference pendulum instead: the LIP integrated with the ZMP
velocity IS-MPC computes, whose state is pulled each tick toward the
estimate (DCM feedback with gain ``dcm_gain``), held within ``dcm_bound`` of
the estimated capture point, and given at once the CoM velocity change the
estimator attributes to a push. On the template plant the reference is the
state itself (:class:`Passthrough`).

The vertical CoM of a position-controlled robot is the kinematic controller's
to track: IS-MPC's z axis starts from the reference, the horizontal axes from
the estimate, or (``estimate_share`` < 1) from the reference moved that share
of the way to the estimate. At 0 IS-MPC plans from the reference pendulum,
which follows the estimate at ``dcm_gain``, within ``dcm_bound`` of its
capture point, and takes a push in at once: a transient the body's own
dynamics cause and recover from (the swing leg's reaction on a small sole)
is then not fed back through IS-MPC at full gain.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from fapa.errors import InputError, RobotError
from fapa.mpc import LipState
from fapa.tables import positive_fields, robot_table


class Stabilizer(Protocol):
    """Turns the estimate into the reference state the body tracks."""

    def reference(
        self, predicted: LipState, com: np.ndarray, velocity: np.ndarray, pushed: np.ndarray
    ) -> LipState:
        """The reference at this tick.

        Args:
            predicted: the reference integrated over the last tick (its ZMP is kept).
            com: estimated CoM position (3,) [m].
            velocity: estimated CoM velocity (3,) [m/s].
            pushed: CoM velocity change (3,) [m/s] attributed to a push over the last tick.
        """
        ...

    def gait_state(self, com: np.ndarray, velocity: np.ndarray, reference: LipState) -> LipState:
        """The state IS-MPC and FAPA start from, given the estimate and this tick's reference."""
        ...


@dataclass(frozen=True)
class Passthrough:
    """The reference is the measured state (the template plant: exact, nothing to track)."""

    def reference(
        self, predicted: LipState, com: np.ndarray, velocity: np.ndarray, pushed: np.ndarray
    ) -> LipState:
        return LipState(np.array(com, float), np.array(velocity, float), predicted.zmp.copy())

    def gait_state(self, com: np.ndarray, velocity: np.ndarray, reference: LipState) -> LipState:
        return gait_state(com, velocity, reference)


@dataclass(frozen=True)
class StabilizerGains:
    """Gains of :class:`DcmStabilizer` (``[stabilizer]`` of ``robot.toml``).

    Attributes:
        dcm_gain: rate at which the reference is pulled toward the estimate [1/s].
        dcm_bound: largest horizontal distance between the reference and the
            estimated capture point [m].
        push_threshold: horizontal CoM velocity change per tick, unexplained by
            the contact forces, that counts as a push [m/s].
        estimate_share: share of the way from the reference to the estimate,
            horizontally, of the state IS-MPC and FAPA start from [-], in [0, 1]
            (1: the estimate; 0: the reference pendulum; module docstring).
        force_difference_gain, force_difference_leak, force_difference_limit:
            the foot force difference control of the full body
            (:class:`fapa.force_difference.ForceDifferenceGains`; gain 0: off).
    """

    dcm_gain: float = 5.0
    dcm_bound: float = 0.02
    push_threshold: float = 0.02
    estimate_share: float = 1.0
    force_difference_gain: float = 0.0
    force_difference_leak: float = 1.0
    force_difference_limit: float = 0.01


def stabilizer_gains(robot_extra: dict[str, Any], robot_name: str) -> StabilizerGains:
    """The stabilizer gains of a robot from its ``robot.toml`` (defaults where absent).

    Raises:
        RobotError: an unknown field, a gain that is not a finite number > 0, or
            an ``estimate_share`` outside [0, 1].
    """
    table, where = robot_table(robot_extra, "stabilizer", robot_name)
    table = dict(table)
    share = table.pop("estimate_share", 1.0)
    gains = positive_fields(StabilizerGains, table, where)
    if isinstance(share, bool) or not isinstance(share, int | float) or not 0.0 <= share <= 1.0:
        raise RobotError(f"{where}.estimate_share: expected a number in [0, 1], got {share!r}")
    return replace(gains, estimate_share=float(share))


@dataclass(frozen=True)
class DcmStabilizer:
    """The reference pendulum pulled toward the estimated DCM (see the module docstring).

    Attributes:
        eta: LIP natural frequency η [1/s].
        gains: feedback gains.
        dt: control period [s].
    """

    eta: float
    gains: StabilizerGains
    dt: float

    def __post_init__(self) -> None:
        if not (self.eta > 0 and self.dt > 0):
            raise InputError(f"stabilizer needs eta > 0 and dt > 0, got {self.eta}, {self.dt}")
        if not 0.0 < self.gains.dcm_gain * self.dt <= 1.0:
            raise InputError(
                f"stabilizer dcm_gain × dt must be in (0, 1], got {self.gains.dcm_gain * self.dt}"
            )

    def reference(
        self, predicted: LipState, com: np.ndarray, velocity: np.ndarray, pushed: np.ndarray
    ) -> LipState:
        c_pred = np.asarray(predicted.com, dtype=float)
        v_pred = np.asarray(predicted.com_velocity, dtype=float)
        kick = np.array([pushed[0], pushed[1], 0.0])
        if float(np.linalg.norm(kick)) > self.gains.push_threshold:
            v_pred = v_pred + kick  # a push: taken in at once and in full
        com = np.asarray(com, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        g = np.array([1.0, 1.0, 0.0]) * (self.gains.dcm_gain * self.dt)
        c = c_pred + g * (com - c_pred)  # horizontal only: the vertical is the
        v = v_pred + g * (velocity - v_pred)  # kinematic controller's (module docstring)
        dcm_error = (c[:2] - com[:2]) + (v[:2] - velocity[:2]) / self.eta
        distance = float(np.linalg.norm(dcm_error))
        bound = self.gains.dcm_bound
        if distance > bound:
            # shrink the horizontal disagreement (position and velocity alike)
            # until the capture points are dcm_bound apart
            keep = bound / distance
            c[:2] = com[:2] + keep * (c[:2] - com[:2])
            v[:2] = velocity[:2] + keep * (v[:2] - velocity[:2])
        return LipState(c, v, predicted.zmp.copy())

    def gait_state(self, com: np.ndarray, velocity: np.ndarray, reference: LipState) -> LipState:
        share = self.gains.estimate_share
        if share == 1.0:  # the estimate itself (exactly)
            return gait_state(com, velocity, reference)
        com = reference.com + share * (np.asarray(com, dtype=float) - reference.com)
        velocity = reference.com_velocity + share * (
            np.asarray(velocity, dtype=float) - reference.com_velocity
        )
        return gait_state(com, velocity, reference)


def gait_state(com: np.ndarray, velocity: np.ndarray, reference: LipState) -> LipState:
    """The state IS-MPC and FAPA start from: the estimate horizontally, the reference in z."""
    c = np.array(com, dtype=float)
    v = np.array(velocity, dtype=float)
    c[2], v[2] = reference.com[2], reference.com_velocity[2]
    return LipState(c, v, reference.zmp.copy())
