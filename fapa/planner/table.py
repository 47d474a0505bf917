"""The ``[plan]`` table of a scene with ``generator = "planner"``.

::

    [plan]
    generator = "planner"
    start = [0.0, 0.0, 0.0]          # [x, y] or [x, y, θ]: midpoint of the feet (default origin)
    goal = [3.0, 0.0]                # [x, y] or [x, y, θ]
    via = [[1.5, 0.5]]               # optional points passed on the way
    step_length = 0.25               # any field of fapa.planner.PlannerParams

A robot's ``robot.toml`` may hold a ``[planner]`` table of the same
parameters: that robot's defaults, which the scene's fields override (a
full-body robot weighs yaw changes more than the template does).
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from typing import Any, get_args

from fapa.errors import SceneError
from fapa.plan import Plan, Side
from fapa.planner.params import PlannerParams, Pose
from fapa.planner.replan import Replanner, ReplanParams
from fapa.planner.search import FootstepPlanner
from fapa.robot import RobotParams
from fapa.world import World

_POSE_FIELDS = ("start", "goal", "via")
_PARAM_FIELDS = {f.name: f for f in fields(PlannerParams)}
_INT_FIELDS = {"max_expansions"}
_ZERO_FIELDS = {"margin", "riser_clearance", "turn_fraction"}
"""Fields that may be 0 besides the weights."""


def planner_fields() -> set[str]:
    """Every field the table may hold."""
    return {"generator", *_POSE_FIELDS, *_PARAM_FIELDS}


def plan_from_table(table: dict[str, Any], where: str, world: World, robot: RobotParams) -> Plan:
    """Parse the table and plan (the planner's errors propagate unchanged).

    Raises:
        SceneError: an unknown or malformed field (names it and the valid choices).
    """
    planner, start, goal, via = _parse(table, where, world, robot)
    return planner.plan(start, goal, via)


def replanner_from_table(
    table: dict[str, Any],
    where: str,
    world: World,
    robot: RobotParams,
    params: ReplanParams | None = None,
) -> Replanner:
    """The on-line replanner toward the table's goal (see :mod:`fapa.planner.replan`)."""
    planner, _, goal, via = _parse(table, where, world, robot)
    return Replanner(planner, goal, via, params if params is not None else ReplanParams())


def robot_params(robot: RobotParams) -> PlannerParams:
    """The planner parameters of a robot: the defaults with its ``[planner]`` table set.

    Raises:
        SceneError: an unknown or malformed field of the robot's table.
    """
    return _params(PlannerParams(), _robot_planner(robot), f"robots/{robot.name}/robot.toml")


def _parse(
    table: dict[str, Any], where: str, world: World, robot: RobotParams
) -> tuple[FootstepPlanner, Pose, Pose, list[Pose]]:
    unknown = set(table) - planner_fields()
    if unknown:
        raise SceneError(
            f"{where}: unknown field(s) {sorted(unknown)} for the planner; "
            f"valid: {', '.join(sorted(planner_fields()))}"
        )
    if "goal" not in table:
        raise SceneError(f"{where}: the planner needs goal = [x, y] or [x, y, theta]")
    start = _pose(table.get("start", [0.0, 0.0, 0.0]), f"{where}.start")
    goal = _pose(table["goal"], f"{where}.goal")
    raw_via = table.get("via", [])
    if not isinstance(raw_via, list):
        raise SceneError(f"{where}.via: expected a list of [x, y] or [x, y, theta] points")
    via = [_pose(v, f"{where}.via[{i}]") for i, v in enumerate(raw_via)]
    params = _params(robot_params(robot), table, where)
    return FootstepPlanner(world, robot, params), start, goal, via


def _robot_planner(robot: RobotParams) -> dict[str, Any]:
    """The robot's ``[planner]`` table (only planner parameters)."""
    where = f"robots/{robot.name}/robot.toml [planner]"
    table = robot.extra.get("planner", {})
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table of planner parameters")
    unknown = set(table) - set(_PARAM_FIELDS)
    if unknown:
        raise SceneError(
            f"{where}: unknown field(s) {sorted(unknown)}; "
            f"valid: {', '.join(sorted(_PARAM_FIELDS))}"
        )
    return table


def _params(params: PlannerParams, table: dict[str, Any], where: str) -> PlannerParams:
    """``params`` with the planner parameters of ``table`` set (checked)."""
    for name in set(table) & set(_PARAM_FIELDS):
        params = replace(params, **{name: _value(name, table[name], f"{where}.{name}")})
    return params


def _pose(value: Any, where: str) -> Pose:
    ok = isinstance(value, list) and len(value) in (2, 3)
    if ok:
        ok = all(_finite(v) for v in value)
    if not ok:
        raise SceneError(
            f"{where}: expected [x, y] or [x, y, theta] (finite numbers), got {value!r}"
        )
    theta = float(value[2]) if len(value) == 3 else None
    return Pose(float(value[0]), float(value[1]), theta)


def _value(name: str, value: Any, where: str) -> Any:
    if name == "first":
        sides = get_args(Side)
        if value not in sides:
            raise SceneError(f"{where}: expected one of {', '.join(sides)}, got {value!r}")
        return value
    if not _finite(value):
        raise SceneError(f"{where}: expected a finite number, got {value!r}")
    if name in _INT_FIELDS:
        if int(value) != value or value < 1:
            raise SceneError(f"{where}: expected a positive integer, got {value!r}")
        return int(value)
    if value < 0.0 or (value == 0.0 and name not in _ZERO_FIELDS and not name.startswith("w_")):
        raise SceneError(f"{where}: expected a positive number, got {value!r}")
    return float(value)


def _finite(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
