"""CoM state estimation for the gait generator on a full-body plant.

IS-MPC needs the CoM position and velocity. On the template plant the state
is exact. On a full-body plant the measured CoM (Pinocchio, from MuJoCo's
joint state) carries the servo tracking lag and contact transients; feeding it
to the MPC unfiltered every tick closes a fast loop through the position
servos that destabilises the robot. The estimator therefore fuses the LIP
prediction of the last tick with the measurement (a constant-gain observer),
and takes the measurement as it is when the two disagree on the capture point
by more than a threshold — a push is felt at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapa.mpc import LipState


@dataclass(frozen=True)
class ComEstimator:
    """Constant-gain fusion of predicted and measured CoM state.

    Attributes:
        eta: LIP natural frequency η [1/s].
        gain: fraction of the measurement error corrected per tick, in (0, 1].
        reset_threshold: capture-point disagreement above which the measurement
            is taken as is [m].
    """

    eta: float
    gain: float = 1.0
    reset_threshold: float = float("inf")

    def update(
        self, predicted: LipState, com: np.ndarray, velocity: np.ndarray
    ) -> tuple[LipState, bool]:
        """The state estimate and whether the measurement was taken as is.

        Args:
            predicted: the LIP state predicted for this tick (its ZMP is kept).
            com: measured CoM position (3,) [m].
            velocity: measured CoM velocity (3,) [m/s].
        """
        dcm_error = (com + velocity / self.eta) - predicted.capture_point(self.eta)
        reset = self.gain >= 1.0 or float(np.linalg.norm(dcm_error[:2])) > self.reset_threshold
        g = 1.0 if reset else self.gain
        c = predicted.com + g * (com - predicted.com)
        v = predicted.com_velocity + g * (velocity - predicted.com_velocity)
        return LipState(c, v, predicted.zmp.copy()), reset
