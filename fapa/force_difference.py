"""Foot force difference control: the two stance soles' heights follow the planned load split.

A position-controlled robot standing on two soles is a closed chain: a
height error between them (an IMU tilt of 3 mrad is 0.7 mm across Talos'
stance) is pressed into the terrain by stiff servos and shows as a
difference of the soles' normal forces, a roll moment on the robot. As in
Kajita et al., 2010 (and Caron et al., ICRA 2019), the difference of the
soles' height references is driven by the error of the measured force
difference against the planned one, δż = K (Δf − Δf*) − δz / T, with
Δf = f_left − f_right from the ankle force/torque sensors and
Δf* = (f_left + f_right)(2 α − 1) for the share α of the weight the
left sole should carry (:meth:`fapa.feedforward.InverseDynamics.load_split`);
the left sole's reference is raised by δz / 2 and the right one lowered as
much. In single support δz is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fapa.kinematics import WholeBodyReference
from fapa.stabilizer import StabilizerGains


@dataclass(frozen=True)
class ForceDifferenceGains:
    """Gains of :class:`ForceDifference` (in ``[stabilizer]`` of ``robot.toml``).

    Attributes:
        gain: K, height-difference rate per force-difference error [m/(N s)] (0: off).
        leak: T, time constant with which δz returns to zero [s].
        limit: largest |δz| [m].
    """

    gain: float = 0.0
    leak: float = 1.0
    limit: float = 0.01

    @classmethod
    def of(cls, stabilizer: StabilizerGains) -> ForceDifferenceGains:
        """The gains a robot's ``[stabilizer]`` table gives (its ``force_difference_*``)."""
        return cls(
            stabilizer.force_difference_gain,
            stabilizer.force_difference_leak,
            stabilizer.force_difference_limit,
        )


class ForceDifference:
    """The height difference δz of the two stance soles (see the module docstring)."""

    def __init__(self, gains: ForceDifferenceGains) -> None:
        self.gains = gains
        self.dz = 0.0
        """Left sole reference minus right sole reference, added [m]."""

    def update(
        self, ref: WholeBodyReference, normal: np.ndarray, share: float, dt: float
    ) -> WholeBodyReference:
        """The reference with the stance soles' heights moved apart by δz, advanced by dt [s].

        Args:
            ref: this tick's reference.
            normal: (2,) measured normal forces of the (left, right) soles [N].
            share: α, the share of the weight the left sole should carry [-].
            dt: control period [s].
        """
        g = self.gains
        if g.gain == 0.0 or ref.support != "double":
            self.dz = 0.0
            return ref
        left, right = float(normal[0]), float(normal[1])
        error = (left - right) - (left + right) * (2.0 * share - 1.0)
        self.dz = float(
            np.clip(self.dz + dt * (g.gain * error - self.dz / g.leak), -g.limit, g.limit)
        )
        half = np.array([0.0, 0.0, 0.5 * self.dz])
        return replace(
            ref,
            left=replace(ref.left, position=ref.left.position + half),
            right=replace(ref.right, position=ref.right.position - half),
        )
