"""Tables of ``robot.toml`` read into frozen dataclasses of positive numbers."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, TypeVar

from fapa.errors import RobotError

T = TypeVar("T")


def positive_fields(cls: type[T], table: dict[str, Any], where: str) -> T:
    """``cls`` built from ``table``; every field optional, a finite number > 0.

    Raises:
        RobotError: an unknown field (the message lists the known ones) or a bad value.
    """
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]  # cls is a dataclass
    values = {}
    for key, raw in table.items():
        if key not in names:
            raise RobotError(f"{where}: unknown field {key!r}; known: {', '.join(names)}")
        try:
            v = float(raw)
        except (TypeError, ValueError) as exc:
            raise RobotError(f"{where}.{key}: expected a number, got {raw!r}") from exc
        if not (math.isfinite(v) and v > 0.0):
            raise RobotError(f"{where}.{key}: expected a finite number > 0, got {raw!r}")
        values[key] = v
    return cls(**values)


def robot_table(robot_extra: dict[str, Any], name: str, robot_name: str) -> tuple[dict, str]:
    """The ``[name]`` table of a robot (empty when absent) and where it is, for messages.

    Raises:
        RobotError: ``[name]`` is not a table.
    """
    where = f"robots/{robot_name}/robot.toml [{name}]"
    table = robot_extra.get(name, {})
    if not isinstance(table, dict):
        raise RobotError(f"{where} must be a table")
    return table, where
