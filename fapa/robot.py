"""Robot gait parameters: what the gait generator needs to know of a robot.

Each robot is a folder of ``robots/`` holding a ``robot.toml``. The template
robot carries the paper's values; a full-body robot (Talos, the Unitree G1)
adds what its MuJoCo model build needs in the same file (``[model]``, see
``fapa/sim/mjcf.py`` and the robots' README files); the README of the
repository lists every field ("Adding a robot").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from fapa import checks
from fapa.errors import RobotError
from fapa.resources import robots_dir

GRAVITY = 9.81
"""Magnitude of the gravity acceleration [m/s²]."""
PAPER_ZMP_BOX = (0.035, 0.035, 0.035)
"""The paper's moving-box size (d_x, d_y, d_z) [m]."""


@dataclass(frozen=True)
class Interval:
    """A closed interval [low, high], in the unit of what it bounds.

    Attributes:
        low: the smallest value allowed.
        high: the largest value allowed.
    """

    low: float
    high: float

    def contains(self, value: float, tol: float = 0.0) -> bool:
        """Whether ``value`` lies in the interval widened by ``tol`` at both ends."""
        return self.low - tol <= value <= self.high + tol


@dataclass(frozen=True)
class GaitBounds:
    """Kinematic and timing bounds of a footstep relative to the previous one (12)–(13).

    In ``robot.toml`` each interval is two entries of ``[gait.bounds]``: ``dz_min``
    and ``dz_max`` give ``dz``, and so on.

    Attributes:
        dz: height change between consecutive footsteps [m].
        dtheta: yaw change between consecutive footsteps [rad].
        t_ds: duration of a double support [s].
        t_ss: duration of a single support [s].
    """

    dz: Interval = Interval(-0.10, 0.10)
    dtheta: Interval = Interval(-0.4, 0.4)
    t_ds: Interval = Interval(0.3, 0.5)
    t_ss: Interval = Interval(0.5, 0.7)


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
        swing_lift: fraction of a height-changing single support the swing sole
            rises (or descends) without moving horizontally (``[gait] swing_lift``,
            optional; :data:`fapa.swing.LIFT_FRACTION` by default) [-].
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
    swing_lift: float = 0.25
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
    return sorted(p.parent.name for p in robots_dir().glob("*/robot.toml") if p.is_file())


_TOP_FIELDS = frozenset(
    {
        "description",
        "mass",
        "foot",
        "gait",
        "controller",
        "estimator",
        "stabilizer",
        "sensing",
        "model",
        "planner",
    }
)
"""The tables and fields of a ``robot.toml``; ``controller``, ``estimator``, ``stabilizer``,
``sensing`` and ``model`` are checked by the full-body modules that read them
(:func:`fapa.run.check_config` calls them), ``planner`` by the footstep planner's
table (:mod:`fapa.planner.table`) when a scene is planned."""
_RANGES: dict[str, tuple[float, float, bool]] = {
    # field(s): (lo, hi, lo open), SI units
    "mass": (0.0, 1000.0, True),
    **dict.fromkeys(("length", "width"), (0.01, 1.0, False)),
    "com_height": (0.1, 3.0, False),
    "swing_height": (0.0, 0.5, False),
    "swing_lift": (0.0, 0.5, False),
    **dict.fromkeys(("dz_min", "dz_max"), (-1.0, 1.0, False)),
    **dict.fromkeys(("dtheta_min", "dtheta_max"), (-math.pi, math.pi, False)),
    **dict.fromkeys(("t_ds_min", "t_ds_max", "t_ss_min", "t_ss_max"), (0.0, 10.0, True)),
    **dict.fromkeys(("gain", "reset_threshold"), (0.0, 1.0, True)),
    "vertex": (-2.0, 2.0, False),
}
"""Range of each number of a ``robot.toml`` (a kinematic-region vertex: |x|, |y| ≤ 2 m)."""
_MAX_VERTICES = 64


def _num(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    return checks.field(table, key, where, _RANGES, RobotError, default)


def _section(data: dict[str, Any], key: str, where: str, fields: set[str]) -> dict[str, Any]:
    if key not in data:
        raise RobotError(f"{where}: missing table [{key}]")
    t = checks.table(data[key], f"{where} [{key}]", RobotError)
    checks.known_fields(t, fields, f"{where} [{key}]", RobotError)
    return t


def _region(raw: object, where: str) -> np.ndarray:
    """A kinematic region: 3..64 finite vertices, strictly convex, counter-clockwise."""
    if (
        not isinstance(raw, list)
        or not 3 <= len(raw) <= _MAX_VERTICES
        or not all(isinstance(v, list) and len(v) == 2 for v in raw)
    ):
        raise RobotError(f"{where}: expected a list of 3 to {_MAX_VERTICES} [x, y] pairs")
    v = np.array(
        [
            [_num({"vertex": c}, "vertex", f"{where}[{i}]") for c in pair]
            for i, pair in enumerate(raw)
        ]
    )
    e = np.roll(v, -1, axis=0) - v
    if np.any(np.linalg.norm(e, axis=1) < 1e-6):
        raise RobotError(f"{where}: two consecutive vertices coincide")
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    area = 0.5 * float(
        np.sum(v[:, 0] * np.roll(v, -1, axis=0)[:, 1] - np.roll(v, -1, axis=0)[:, 0] * v[:, 1])
    )
    if np.any(turn <= 0.0) or area < 1e-4:
        raise RobotError(
            f"{where}: must be a strictly convex polygon, counter-clockwise, of area >= 1e-4 m² "
            f"(got area {area:.3g} m²)"
        )
    return v


def _bounds(gait: dict[str, Any], where: str) -> GaitBounds:
    w = f"{where} [gait.bounds]"
    names = [f.name for f in fields(GaitBounds)]
    tab = checks.table(gait.get("bounds", {}), w, RobotError)
    checks.known_fields(tab, {f"{n}_{end}" for n in names for end in ("min", "max")}, w, RobotError)
    defaults = GaitBounds()
    ends = {
        n: (
            _num(tab, f"{n}_min", w, getattr(defaults, n).low),
            _num(tab, f"{n}_max", w, getattr(defaults, n).high),
        )
        for n in names
    }
    for n, (lo, hi) in ends.items():
        if lo > hi:
            raise RobotError(f"{w}.{n}_min: must be <= {n}_max ({hi:g}), got {lo:g}")
    return GaitBounds(**{n: Interval(lo, hi) for n, (lo, hi) in ends.items()})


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

    Every field is checked for its type and range (``_RANGES``); unknown
    fields are refused.

    Args:
        name: folder name under ``robots/`` (see :func:`available_robots`).

    Raises:
        RobotError: unknown robot (the message lists the known ones) or a
            malformed ``robot.toml`` (the message names the field).
    """
    available = available_robots()
    if name not in available:
        raise RobotError(f"unknown robot {name!r}; available: {', '.join(available)}")
    path = robots_dir() / name / "robot.toml"
    where = f"robots/{name}/robot.toml"
    data, _ = checks.read_toml(path, "robot file", RobotError)
    checks.known_fields(data, _TOP_FIELDS, where, RobotError)
    gait = _section(
        data,
        "gait",
        where,
        {"com_height", "swing_height", "swing_lift", "kinematic_region", "bounds", "zmp_box"},
    )
    foot = _section(data, "foot", where, {"length", "width"})
    for key in ("controller", "estimator", "stabilizer", "sensing", "model"):
        if key in data:
            checks.table(data[key], f"{where} [{key}]", RobotError)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise RobotError(f"{where}: description: expected a string, got {description!r}")
    if "kinematic_region" not in gait:
        raise RobotError(f"{where} [gait]: missing field 'kinematic_region'")
    rest = {k: v for k, v in data.items() if k not in ("name", "description", "gait", "foot")}
    length = _num(foot, "length", f"{where} [foot]")
    width = _num(foot, "width", f"{where} [foot]")
    return RobotParams(
        name=name,
        description=description,
        com_height=_num(gait, "com_height", f"{where} [gait]"),
        foot_length=length,
        foot_width=width,
        kinematic_region=_region(gait["kinematic_region"], f"{where} [gait] kinematic_region"),
        bounds=_bounds(gait, where),
        swing_height=_num(gait, "swing_height", f"{where} [gait]", 0.05),
        swing_lift=_num(gait, "swing_lift", f"{where} [gait]", 0.25),
        mass=_num(data, "mass", where, 1.0),
        zmp_box=_zmp_box(gait.get("zmp_box", PAPER_ZMP_BOX), (length, width), f"{where} [gait]"),
        extra=rest,
    )
