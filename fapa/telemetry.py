"""What one control tick of a run reports: plain data for the recorder and the summary."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class SoleFrame:
    """A sole pose.

    Attributes:
        side: ``"left"`` or ``"right"``.
        position: (3,) sole centre [m] (world).
        yaw: [rad].
        in_contact: the sole is a support at this tick.
    """

    side: str
    position: np.ndarray
    yaw: float
    in_contact: bool


@dataclass(frozen=True, eq=False)
class TickRecord:
    """Everything one 100 Hz tick reports (world frame, SI units).

    Attributes:
        t: time [s].
        com: (3,) CoM position (measured on full-body plants) [m].
        com_velocity: (3,) [m/s].
        zmp: (3,) ZMP of the gait generator [m].
        capture_point: (3,) p_c + ṗ_c / η (z includes the rest height) [m].
        box_centre: (3,) moving-box centre [m].
        box_size: (3,) moving-box size [m].
        box_yaw: yaw of the box axes (the support foot's) [rad].
        zmp_prediction: (K, 3) predicted ZMP, decimated [m].
        soles: the two sole references (support and swing).
        mpc_solve_ms: IS-MPC solve time of the tick [ms].
        margins: (3,) feasibility margins of eq. (9) [m].
        com_reference: (3,) CoM reference sent to the kinematic controller [m], if any.
        sole_measured: measured sole poses (full-body plants).
        contact_forces: side → (3,) sole contact force [N], the mean over the tick
            (full-body plants).
        tracking_error: name → error (e.g. ``"com"``, ``"swing"``) [m].
        estimation_error: name → |estimate − truth| (``"com"`` [m], ``"com_velocity"``
            [m/s], ``"capture_point"`` [m]; full-body plants, scored, never fed back).
        body_positions: (B, 3) body positions [m] (full-body plants).
        body_quaternions: (B, 4) body orientations, xyzw (full-body plants).
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    zmp: np.ndarray
    capture_point: np.ndarray
    box_centre: np.ndarray
    box_size: np.ndarray
    box_yaw: float
    zmp_prediction: np.ndarray
    soles: tuple[SoleFrame, ...]
    mpc_solve_ms: float
    margins: np.ndarray
    com_reference: np.ndarray | None = None
    sole_measured: tuple[SoleFrame, ...] = ()
    contact_forces: dict[str, np.ndarray] = field(default_factory=dict)
    tracking_error: dict[str, float] = field(default_factory=dict)
    estimation_error: dict[str, float] = field(default_factory=dict)
    body_positions: np.ndarray | None = None
    body_quaternions: np.ndarray | None = None
