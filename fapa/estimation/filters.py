"""Linear Kalman filters of the estimator: base translation and CoM, one per axis with shared gains.

Both filters run the same model on the three world axes with the same noise,
so one covariance serves all three (the gains are equal per axis): the state
is stored as (n, 3) arrays, a column per axis.
"""

from __future__ import annotations

import numpy as np


class AxisKalman:
    """A linear Kalman filter on three axes at once, states as rows of an (n, 3) array.

    Args:
        transition: (n, n) state transition F.
        process: (n, n) process noise covariance Q.
        covariance: (n, n) initial covariance P.
    """

    def __init__(self, transition: np.ndarray, process: np.ndarray, covariance: np.ndarray) -> None:
        self.F = np.asarray(transition, dtype=float)
        self.Q = np.asarray(process, dtype=float)
        self.P = np.asarray(covariance, dtype=float).copy()
        self.x = np.zeros((self.F.shape[0], 3))

    def predict(self, input_effect: np.ndarray | None = None) -> None:
        """x ← F x + u (u: (n, 3) effect of the known input), P ← F P Fᵀ + Q."""
        self.x = self.F @ self.x
        if input_effect is not None:
            self.x += input_effect
        self.P = self.F @ self.P @ self.F.T + self.Q

    def update(self, row: int, measurement: np.ndarray, variance: float) -> None:
        """Correct with a measurement (3,) of state ``row`` on every axis, of the given variance."""
        s = self.P[row, row] + variance
        gain = self.P[:, row] / s
        # outer products by broadcasting (np.outer's own arithmetic, without its overhead)
        self.x += gain[:, None] * (np.asarray(measurement) - self.x[row])[None, :]
        self.P -= gain[:, None] * self.P[row, :][None, :]


def constant_acceleration(dt: float, accel_noise: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of a (position, velocity) state driven by an acceleration of noise σ [m/s²]."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([[0.5 * dt * dt], [dt]])
    return F, accel_noise**2 * (G @ G.T)


def with_disturbance(
    dt: float, accel_noise: float, disturbance_walk: float
) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of (position, velocity, unknown acceleration d); d is a random walk [m/s²/√s]."""
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    G = np.array([[0.5 * dt * dt], [dt], [0.0]])
    Q = accel_noise**2 * (G @ G.T)
    Q[2, 2] = disturbance_walk**2 * dt
    return F, Q
