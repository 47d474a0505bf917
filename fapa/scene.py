"""Scene files: terrain blocks plus a candidate footstep plan, in TOML.

A scene is ``scenes/<name>.toml`` (or any path)::

    description = "one line"

    [[blocks]]                       # the world of stairs (fapa.world.Block)
    x = 0.0; y = 0.0; lx = 4.0; ly = 2.0; z = 0.0; yaw = 0.0

    [plan]                           # either a generator ...
    generator = "walk"               # along a polyline, heights from the patches;
                                     # footsteps that miss their patch move onto it
    waypoints = [[0.0, 0.0], [2.0, 0.0]]
    step_length = 0.25; step_width = 0.2; t_ds = 0.4; t_ss = 0.6
    first = "left"; t_init = 1.0; final_stand = 1.0

    # ... or the footstep planner (fapa.planner.table lists its fields)
    # generator = "planner"; goal = [3.0, 0.0]

    # ... or explicit footsteps (z defaults to the height of the terrain under it)
    # [[plan.footsteps]]
    # x = 0.0; y = 0.1; theta = 0.0; t_ds = 0.0; t_ss = 0.0; side = "left"

The same file builds the template world and the MuJoCo terrain.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fapa.errors import FapaError, SceneError
from fapa.plan import Footstep, Plan, validate_plan, walk_plan
from fapa.planner import snap_walk
from fapa.planner.replan import Replanner
from fapa.planner.table import plan_from_table, replanner_from_table
from fapa.resources import scenes_dir
from fapa.robot import RobotParams
from fapa.world import Block, World, build_world

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_BLOCK_FIELDS = {"x", "y", "lx", "ly", "z", "yaw"}
_WALK_FIELDS = {
    "generator",
    "waypoints",
    "step_length",
    "step_width",
    "t_ds",
    "t_ss",
    "first",
    "t_init",
    "final_stand",
}
_STEP_FIELDS = {"x", "y", "z", "theta", "t_ds", "t_ss", "side"}
_TOP_FIELDS = {"description", "blocks", "plan"}


@dataclass(frozen=True)
class Scene:
    """A parsed scene file (not yet built for a robot).

    Attributes:
        name: file stem.
        description: one line.
        path: the file.
        blocks: terrain blocks.
        plan: the raw ``[plan]`` table (validated for its fields).
    """

    name: str
    description: str
    path: Path
    blocks: tuple[Block, ...]
    plan: dict[str, Any]

    def build(self, robot: RobotParams) -> tuple[World, Plan]:
        """The world (patches reduced by the robot's foot radius) and the candidate plan.

        Raises:
            SceneError: the terrain or the plan cannot be built (names the file).
            PlanError: the plan violates the world or the robot's bounds.
        """
        b = robot.bounds
        try:
            world = build_world(self.blocks, robot.foot_radius, b.dz_min, b.dz_max)
        except SceneError as exc:
            raise SceneError(f"{self.path.name}: {exc}") from exc
        plan = self._plan(world, robot)
        validate_plan(plan, world, robot)
        return world, plan

    def replanner(self, world: World, robot: RobotParams) -> Replanner | None:
        """The on-line replanner toward the scene's goal (planner scenes only, else None)."""
        if self.plan.get("generator") != "planner":
            return None
        return replanner_from_table(self.plan, f"{self.path.name} [plan]", world, robot)

    def _plan(self, world: World, robot: RobotParams) -> Plan:
        where = f"{self.path.name} [plan]"
        p = self.plan
        if "footsteps" in p:
            extra = set(p) - {"footsteps", "t_init"}
            if extra:
                raise SceneError(f"{where}: unknown field(s) {sorted(extra)} beside footsteps")
            steps = []
            for i, f in enumerate(p["footsteps"]):
                w = f"{where} footsteps[{i}]"
                if not isinstance(f, dict):
                    raise SceneError(f"{w}: expected a table")
                unknown = set(f) - _STEP_FIELDS
                if unknown:
                    raise SceneError(f"{w}: unknown field(s) {sorted(unknown)}")
                x, y = _num(f, "x", w), _num(f, "y", w)
                z = f.get("z")
                if z is None:
                    h = world.height_at((x, y))
                    if h is None:
                        raise SceneError(f"{w}: ({x}, {y}) is off the terrain")
                    z = h
                side = f.get("side")
                if side not in ("left", "right"):
                    raise SceneError(f"{w}.side: expected 'left' or 'right', got {side!r}")
                steps.append(
                    Footstep(
                        x,
                        y,
                        _num({"z": z}, "z", w),
                        _num(f, "theta", w, 0.0),
                        _num(f, "t_ds", w, 0.0),
                        _num(f, "t_ss", w, 0.0),
                        side,
                    )
                )
            if len(steps) < 3:
                raise SceneError(f"{where}: footsteps needs at least 3 entries")
            return Plan(tuple(steps), _num(p, "t_init", where, 1.0))
        gen = p.get("generator")
        if gen == "planner":
            return plan_from_table(p, where, world, robot)
        if gen != "walk":
            raise SceneError(
                f"{where}.generator: expected 'walk', 'planner' or a footsteps list, got {gen!r}"
            )
        unknown = set(p) - _WALK_FIELDS
        if unknown:
            raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
        wps = p.get("waypoints")
        if (
            not isinstance(wps, list)
            or len(wps) < 2
            or not all(isinstance(q, list) and len(q) == 2 for q in wps)
        ):
            raise SceneError(f"{where}.waypoints: expected a list of at least two [x, y] pairs")
        first = p.get("first", "left")
        if first not in ("left", "right"):
            raise SceneError(f"{where}.first: expected 'left' or 'right', got {first!r}")
        try:
            step_length = _num(p, "step_length", where)
            walk = walk_plan(
                [[float(a), float(c)] for a, c in wps],
                step_length=step_length,
                step_width=_num(p, "step_width", where),
                t_ds=_num(p, "t_ds", where),
                t_ss=_num(p, "t_ss", where),
                heights=world,
                first=first,
                final_stand=_num(p, "final_stand", where, 1.0),
                t_init=_num(p, "t_init", where, 1.0),
            )
        except (TypeError, ValueError) as exc:
            raise SceneError(f"{where}.waypoints: {exc}") from exc
        except FapaError as exc:
            raise SceneError(f"{where}: {exc}") from exc
        return snap_walk(walk, world, robot, max_move=step_length)


def _num(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise SceneError(f"{where}: missing field {key!r}")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SceneError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def available_scenes() -> list[tuple[str, str]]:
    """(name, description) of every shipped scene."""
    out = []
    for path in sorted(scenes_dir().glob("*.toml")):
        try:
            desc = str(tomllib.loads(path.read_text()).get("description", ""))
        except (tomllib.TOMLDecodeError, OSError):
            desc = "(unreadable)"
        out.append((path.stem, desc))
    return out


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a shipped scene by name, or a scene file by path.

    Raises:
        SceneError: unknown name (lists the shipped scenes), unreadable file, or
            a malformed field (names the file and the field).
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".toml" and "/" not in text and "\\" not in text:
        path = scenes_dir() / f"{text}.toml"
        if not path.is_file():
            names = ", ".join(n for n, _ in available_scenes())
            raise SceneError(
                f"unknown scene {text!r}; available: {names} (or give a path to a .toml file)"
            )
    if not path.is_file():
        raise SceneError(f"scene file {text!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path.name}: not valid TOML: {exc}") from exc
    except OSError as exc:
        raise SceneError(f"{path.name}: cannot read: {exc}") from exc
    unknown = set(data) - _TOP_FIELDS
    if unknown:
        raise SceneError(f"{path.name}: unknown top-level field(s) {sorted(unknown)}")
    raw_blocks = data.get("blocks")
    if not isinstance(raw_blocks, list) or not raw_blocks:
        raise SceneError(f"{path.name}: 'blocks' must be a non-empty array of tables ([[blocks]])")
    blocks = []
    for i, b in enumerate(raw_blocks):
        where = f"{path.name} blocks[{i}]"
        if not isinstance(b, dict):
            raise SceneError(f"{where}: expected a table")
        unknown = set(b) - _BLOCK_FIELDS
        if unknown:
            raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
        vals = {k: _num(b, k, where, 0.0 if k == "yaw" else None) for k in _BLOCK_FIELDS}
        for k in ("lx", "ly"):
            if vals[k] <= 0.0:
                raise SceneError(f"{where}.{k}: must be > 0, got {vals[k]}")
        blocks.append(Block(**vals))
    plan = data.get("plan")
    if not isinstance(plan, dict):
        raise SceneError(f"{path.name}: missing [plan] table")
    return Scene(
        name=path.stem,
        description=str(data.get("description", "")),
        path=path,
        blocks=tuple(blocks),
        plan=plan,
    )
