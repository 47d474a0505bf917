"""CoM state estimation for the gait generator on a full-body plant.

IS-MPC needs the CoM position and velocity. On the template plant the state
is exact. On a full-body plant the measured CoM (Pinocchio, from MuJoCo's
joint state) carries what the LIP does not model: the angular momentum of the
swinging leg, foot impacts, servo tracking transients. These make the measured
capture point wander ±5–15 mm around the LIP's within a step (single ticks at
touchdown more), while the whole feasibility margin of IS-MPC is about ±17 mm;
the kinematic controller corrects these deviations by itself within a few
hundred milliseconds. Feeding the raw measurement to the MPC every tick spends
the margin on them (and closing that fast loop through the position servos
destabilised the robot). The estimator therefore

1. predicts with the LIP (the state the gait generator integrated over the last
   tick) plus, when the plant measures it, the CoM velocity change that
   external forces caused during the tick (a push: total momentum change minus
   the sole contact impulses and gravity) — a push is felt at once and in full,
   as on the template plant;
2. corrects the prediction toward the measured CoM position and velocity with
   a constant gain per tick (a constant-gain observer: what the prediction
   misses but persists, e.g. a slow drift, is taken in within ≈ 1/gain ticks);
3. keeps the horizontal capture point of the estimate within
   ``reset_threshold`` of the measured one: a disagreement beyond it (a push
   whose force is not measured) is taken in at once, without the jump of a
   full reset to the measurement, which would also take in the transient of
   that tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapa.errors import InputError
from fapa.mpc import LipState


@dataclass(frozen=True)
class ComEstimator:
    """Constant-gain fusion of the predicted and the measured CoM state.

    Attributes:
        eta: LIP natural frequency η [1/s].
        gain: fraction of the measurement error corrected per tick, in (0, 1];
            1 takes the measurement as it is.
        reset_threshold: largest horizontal distance kept between the estimated
            and the measured capture point [m].
    """

    eta: float
    gain: float = 1.0
    reset_threshold: float = float("inf")

    def __post_init__(self) -> None:
        if not self.eta > 0:
            raise InputError(f"estimator eta must be > 0 [1/s], got {self.eta}")
        if not 0.0 < self.gain <= 1.0:
            raise InputError(f"estimator gain must be in (0, 1], got {self.gain}")
        if not self.reset_threshold >= 0.0:
            raise InputError(
                f"estimator reset_threshold must be >= 0 [m], got {self.reset_threshold}"
            )

    def update(
        self,
        predicted: LipState,
        com: np.ndarray,
        velocity: np.ndarray,
        external_velocity_change: np.ndarray | None = None,
    ) -> tuple[LipState, bool]:
        """The state estimate, and whether the threshold held it to the measurement.

        Args:
            predicted: the LIP state predicted for this tick (its ZMP is kept).
            com: measured CoM position (3,) [m].
            velocity: measured CoM velocity (3,) [m/s].
            external_velocity_change: CoM velocity change (3,) [m/s] caused over
                the last tick by forces other than gravity and the sole
                contacts (external impulse / mass), if the plant measures it.
        """
        c_pred = np.asarray(predicted.com, dtype=float)
        v_pred = np.asarray(predicted.com_velocity, dtype=float)
        if external_velocity_change is not None:
            v_pred = v_pred + np.asarray(external_velocity_change, dtype=float)
        com = np.asarray(com, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        g = self.gain
        c = c_pred + g * (com - c_pred)
        v = v_pred + g * (velocity - v_pred)
        dcm_error = (c[:2] - com[:2]) + (v[:2] - velocity[:2]) / self.eta
        distance = float(np.linalg.norm(dcm_error))
        held = g < 1.0 and distance > self.reset_threshold
        if held:
            # shrink the horizontal disagreement (position and velocity alike)
            # until the capture points are reset_threshold apart
            keep = self.reset_threshold / distance
            c[:2] = com[:2] + keep * (c[:2] - com[:2])
            v[:2] = velocity[:2] + keep * (v[:2] - velocity[:2])
        return LipState(c, v, predicted.zmp.copy()), held

    def capture_point_error(
        self, estimate: LipState, com: np.ndarray, velocity: np.ndarray
    ) -> np.ndarray:
        """Estimated minus measured capture point (3,) [m]."""
        return estimate.capture_point(self.eta) - (
            np.asarray(com, dtype=float) + np.asarray(velocity, dtype=float) / self.eta
        )
