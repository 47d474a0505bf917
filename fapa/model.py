"""The 3D LIP template model (eq. 1) and its exact discretization.

Per axis the state is (CoM position, CoM velocity, ZMP position) and the input
is the ZMP velocity, held constant over each sampling interval δ. The z axis
is the same model once the CoM height is shifted by the rest height g / η²
(the CoM sits g / η² above the ZMP at equilibrium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fapa.robot import GRAVITY


@dataclass(frozen=True)
class LipModel:
    """Exact discretization of one LIP axis, ẍ_c = η² (x_c − x_z), input ẋ_z.

    Attributes:
        eta: natural frequency η [1/s].
        dt: sampling interval δ [s].
    """

    eta: float
    dt: float

    @property
    def A(self) -> np.ndarray:
        """State matrix (3, 3) of x⁺ = A x + B u, state (x_c, ẋ_c, x_z)."""
        ch, sh, eta = math.cosh(self.eta * self.dt), math.sinh(self.eta * self.dt), self.eta
        return np.array(
            [[ch, sh / eta, 1.0 - ch], [eta * sh, ch, -eta * sh], [0.0, 0.0, 1.0]],
        )

    @property
    def B(self) -> np.ndarray:
        """Input vector (3,) of x⁺ = A x + B u, input ẋ_z [m/s]."""
        ch, sh, eta, d = (
            math.cosh(self.eta * self.dt),
            math.sinh(self.eta * self.dt),
            self.eta,
            self.dt,
        )
        return np.array([d - sh / eta, 1.0 - ch, d])

    @property
    def rest_height(self) -> float:
        """CoM height above the ZMP at equilibrium, g / η² [m]."""
        return GRAVITY / self.eta**2


def lip_flow(
    eta: float,
    state: np.ndarray,
    zmp_velocity: np.ndarray,
    duration: float,
    acceleration: np.ndarray | None = None,
) -> np.ndarray:
    """Integrate the 3D LIP exactly over ``duration`` with constant inputs.

    The dynamics are p̈_c = η² (p_c − p_z) + g + a with ṗ_z constant, where
    a is an extra constant CoM acceleration (a push).

    Args:
        eta: natural frequency η [1/s].
        state: (3, 3) rows x, y, z; columns CoM position [m], CoM velocity
            [m/s], ZMP position [m] (world frame).
        zmp_velocity: (3,) ZMP velocity [m/s].
        duration: integration time [s] (≥ 0).
        acceleration: (3,) extra CoM acceleration [m/s²], default none.

    Returns:
        The (3, 3) state after ``duration``.
    """
    if duration <= 0.0:
        return np.array(state, dtype=float, copy=True)
    ch, sh = math.cosh(eta * duration), math.sinh(eta * duration)
    c = np.asarray(state[:, 0], dtype=float)
    v = np.asarray(state[:, 1], dtype=float)
    z = np.asarray(state[:, 2], dtype=float)
    u = np.asarray(zmp_velocity, dtype=float)
    # Constant forcing of each axis: gravity on z and the push.
    a = np.array([0.0, 0.0, -GRAVITY])
    if acceleration is not None:
        a = a + np.asarray(acceleration, dtype=float)
    # The deviation e = x_c − x_z + a/η² from the forced equilibrium obeys
    # ë = η² e with ė = v − u (u constant): integrate it in closed form.
    e = c - z + a / eta**2
    e_dot = v - u
    e_new = ch * e + (sh / eta) * e_dot
    e_dot_new = eta * sh * e + ch * e_dot
    out = np.empty((3, 3))
    out[:, 2] = z + u * duration
    out[:, 0] = e_new + out[:, 2] - a / eta**2
    out[:, 1] = e_dot_new + u
    return out
