"""Robot gait parameters: what the gait generator needs to know of a robot.

Each robot is a folder of ``robots/`` holding a ``robot.toml``. The template
robot carries the paper's values; a full-body robot (Talos, the Unitree G1)
adds what its MuJoCo model build needs in the same file (``[model]``, see
``fapa/sim/mjcf.py`` and the robots' README files); the README of the
repository lists every field ("Adding a robot").
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fapa.errors import RobotError
from fapa.resources import robots_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

GRAVITY = 9.81
"""Magnitude of the gravity acceleration [m/s²]."""
PAPER_ZMP_BOX = (0.035, 0.035, 0.035)
"""The paper's moving-box size (d_x, d_y, d_z) [m]."""


@dataclass(frozen=True)
class GaitBounds:
    """Kinematic and timing bounds of a footstep relative to the previous one (12)–(13).

    Attributes:
        dz_min: lowest height change between consecutive footsteps [m].
        dz_max: highest height change between consecutive footsteps [m].
        dtheta_min: lowest yaw change between consecutive footsteps [rad].
        dtheta_max: highest yaw change between consecutive footsteps [rad].
        t_ds_min: shortest double support [s].
        t_ds_max: longest double support [s].
        t_ss_min: shortest single support [s].
        t_ss_max: longest single support [s].
    """

    dz_min: float = -0.10
    dz_max: float = 0.10
    dtheta_min: float = -0.4
    dtheta_max: float = 0.4
    t_ds_min: float = 0.3
    t_ds_max: float = 0.5
    t_ss_min: float = 0.5
    t_ss_max: float = 0.7


@dataclass(frozen=True)
class RobotParams:
    """Gait parameters of one robot, SI units.

    Attributes:
        name: folder name under ``robots/``.
        description: one line.
        com_height: CoM height above the ZMP at rest [m]; sets η = sqrt(g / h).
        foot_length: sole length along the foot x axis [m].
        foot_width: sole width along the foot y axis [m].
        kinematic_region: (V, 2) vertices [m], counter-clockwise, of the region
            where a *left* footstep may be placed in the frame of the previous
            (right) footstep; mirrored in y for a right footstep.
        bounds: height, yaw and timing bounds.
        swing_height: apex height of the swing foot above the higher end point [m].
        mass: total mass [kg] (1 for the template: pushes are accelerations).
        zmp_box: size (d_x, d_y, d_z) [m] of IS-MPC's moving box, the region of the
            ZMP around the support foot's centre (``[gait] zmp_box``, optional; the
            paper's 0.035 m on each axis by default).
        extra: the rest of ``robot.toml`` (model build inputs of full-body robots).
    """

    name: str
    description: str
    com_height: float
    foot_length: float
    foot_width: float
    kinematic_region: np.ndarray
    bounds: GaitBounds = field(default_factory=GaitBounds)
    swing_height: float = 0.05
    mass: float = 1.0
    zmp_box: tuple[float, float, float] = PAPER_ZMP_BOX
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def eta(self) -> float:
        """Natural frequency of the LIP, sqrt(g / com_height) [1/s]."""
        return math.sqrt(GRAVITY / self.com_height)

    @property
    def foot_radius(self) -> float:
        """Radius of the circle circumscribing the sole [m]."""
        return 0.5 * math.hypot(self.foot_length, self.foot_width)

    def region_for(self, side: str) -> np.ndarray:
        """Kinematic region vertices (counter-clockwise) for a footstep of ``side``.

        Args:
            side: ``"left"`` or ``"right"``: the side of the footstep being placed.
        """
        v = np.asarray(self.kinematic_region, dtype=float)
        if side == "left":
            return v.copy()
        if side == "right":
            mirrored = v * np.array([1.0, -1.0])
            return mirrored[::-1].copy()  # mirroring flips the orientation
        raise RobotError(f"unknown foot side {side!r}; expected 'left' or 'right'")

    @property
    def folder(self) -> Path:
        """The robot's folder under ``robots/``."""
        return robots_dir() / self.name


def available_robots() -> list[str]:
    """Names of the robots shipped in ``robots/``."""
    return sorted(p.parent.name for p in robots_dir().glob("*/robot.toml"))


def _get(table: dict[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise RobotError(f"{where}: missing field {key!r}")
    return table[key]


def _zmp_box(raw: Any, foot: tuple[float, float], where: str) -> tuple[float, float, float]:
    """Three sizes > 0 [m], the horizontal ones within the sole (length, width)."""
    try:
        box = tuple(float(v) for v in raw)
    except (TypeError, ValueError) as exc:
        raise RobotError(f"{where} zmp_box: expected [d_x, d_y, d_z] in m, got {raw!r}") from exc
    if len(box) != 3 or not all(math.isfinite(v) and v > 0.0 for v in box):
        raise RobotError(f"{where} zmp_box: expected 3 finite sizes > 0 [m], got {raw!r}")
    if box[0] > foot[0] or box[1] > foot[1]:
        raise RobotError(f"{where} zmp_box: {box[:2]} does not fit in the sole {foot} [m]")
    return (box[0], box[1], box[2])


def load_robot(name: str) -> RobotParams:
    """Load the gait parameters of a shipped robot.

    Args:
        name: folder name under ``robots/`` (see :func:`available_robots`).

    Raises:
        RobotError: unknown robot (the message lists the known ones) or a
            malformed ``robot.toml`` (the message names the field).
    """
    path = robots_dir() / name / "robot.toml"
    if not path.is_file():
        raise RobotError(f"unknown robot {name!r}; available: {', '.join(available_robots())}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RobotError(f"{path.name} of robot {name!r}: {exc}") from exc
    where = f"robots/{name}/robot.toml"
    gait = _get(data, "gait", where)
    foot = _get(data, "foot", where)
    region = np.asarray(_get(gait, "kinematic_region", where + " [gait]"), dtype=float)
    if region.ndim != 2 or region.shape[1] != 2 or region.shape[0] < 3:
        raise RobotError(f"{where} [gait] kinematic_region: expected a list of >= 3 [x, y] pairs")
    bounds_tab = gait.get("bounds", {})
    try:
        bounds = GaitBounds(**bounds_tab)
    except TypeError as exc:
        raise RobotError(f"{where} [gait.bounds]: {exc}") from exc
    length = float(_get(foot, "length", where + " [foot]"))
    width = float(_get(foot, "width", where + " [foot]"))
    zmp_box = _zmp_box(gait.get("zmp_box", PAPER_ZMP_BOX), (length, width), where + " [gait]")
    rest = {k: v for k, v in data.items() if k not in ("name", "description", "gait", "foot")}
    return RobotParams(
        name=name,
        description=str(data.get("description", "")),
        com_height=float(_get(gait, "com_height", where + " [gait]")),
        foot_length=length,
        foot_width=width,
        kinematic_region=region,
        bounds=bounds,
        swing_height=float(gait.get("swing_height", 0.05)),
        mass=float(data.get("mass", 1.0)),
        zmp_box=zmp_box,
        extra=rest,
    )
