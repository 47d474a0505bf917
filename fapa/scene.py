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
    # max_footsteps = 2000           # allow a plan longer than MAX_FOOTSTEPS

    # ... or the footstep planner (fapa.planner.table lists its fields)
    # generator = "planner"; goal = [3.0, 0.0]

    # ... or explicit footsteps (z defaults to the height of the terrain under it)
    # [[plan.footsteps]]
    # x = 0.0; y = 0.1; theta = 0.0; t_ds = 0.0; t_ss = 0.0; side = "left"

The same file builds the template world and the MuJoCo terrain. Ranges
(refused outside, naming the field): coordinates within
:data:`fapa.checks.WORLD_EXTENT`, block sizes in (0, 2·extent], at most
:data:`MAX_BLOCKS` blocks, ``step_length`` and ``step_width`` in
[0.01, 2] m, ``t_ds`` and ``t_ss`` in (0, 10] s, ``t_init`` and
``final_stand`` in [0, 60] s, at most ``max_footsteps`` footsteps (default
:data:`MAX_FOOTSTEPS`, up to :data:`FOOTSTEPS_LIMIT`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fapa import checks
from fapa.checks import WORLD_EXTENT
from fapa.errors import FapaError, InputError, SceneError
from fapa.plan import Footstep, Plan, validate_plan, walk_plan
from fapa.planner import snap_walk
from fapa.planner.replan import Replanner, ReplanParams
from fapa.planner.table import plan_from_table, replanner_from_table
from fapa.resources import scenes_dir
from fapa.robot import RobotParams
from fapa.world import Block, World, build_world

MAX_BLOCKS = 1000
"""Most terrain blocks in a scene."""
MAX_FOOTSTEPS = 1000
"""Most footsteps of a plan unless its ``max_footsteps`` field allows more."""
FOOTSTEPS_LIMIT = 100_000
"""Largest ``max_footsteps`` a scene may ask for."""
MAX_WAYPOINTS = 1000
"""Most waypoints of a walk."""
_RANGES: dict[str, tuple[float, float, bool]] = {
    # field(s): (lo, hi, lo open)
    **dict.fromkeys(("x", "y", "z"), (-WORLD_EXTENT, WORLD_EXTENT, False)),
    **dict.fromkeys(("lx", "ly"), (0.0, 2.0 * WORLD_EXTENT, True)),
    **dict.fromkeys(("yaw", "theta"), (-2.0 * math.pi, 2.0 * math.pi, False)),
    **dict.fromkeys(("step_length", "step_width"), (0.01, 2.0, False)),
    **dict.fromkeys(("t_ds", "t_ss"), (0.0, 10.0, True)),
    **dict.fromkeys(("t_init", "final_stand"), (0.0, 60.0, False)),
}
"""Range of each numeric field of a scene [m, rad, s]."""
_STEP_TIMES = (0.0, 60.0, False)
"""Range of an explicit footstep's t_ds and t_ss (the last t_ss is the final stand) [s]."""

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
    "max_footsteps",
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
            world = build_world(self.blocks, robot.foot_radius, b.dz.low, b.dz.high)
        except SceneError as exc:
            raise SceneError(f"{self.path.name}: {exc}") from exc
        plan = self._plan(world, robot)
        validate_plan(plan, world, robot)
        return world, plan

    def replanner(
        self, world: World, robot: RobotParams, params: ReplanParams | None = None
    ) -> Replanner | None:
        """The on-line replanner toward the scene's goal (planner scenes only, else None)."""
        if self.plan.get("generator") != "planner":
            return None
        return replanner_from_table(self.plan, f"{self.path.name} [plan]", world, robot, params)

    def _plan(self, world: World, robot: RobotParams) -> Plan:
        where = f"{self.path.name} [plan]"
        p = self.plan
        limit = _max_footsteps(p, where)
        if "footsteps" in p:
            checks.known_fields(p, {"footsteps", "t_init", "max_footsteps"}, where, SceneError)
            return _explicit_plan(p, world, where, limit)
        gen = p.get("generator")
        if gen == "planner":
            return plan_from_table(p, where, world, robot)
        if gen != "walk":
            raise SceneError(
                f"{where}.generator: expected 'walk', 'planner' or a footsteps list, got {gen!r}"
            )
        checks.known_fields(p, _WALK_FIELDS, where, SceneError)
        wps = p.get("waypoints")
        if (
            not isinstance(wps, list)
            or not 2 <= len(wps) <= MAX_WAYPOINTS
            or not all(isinstance(q, list) and len(q) == 2 for q in wps)
        ):
            raise SceneError(
                f"{where}.waypoints: expected a list of 2 to {MAX_WAYPOINTS} [x, y] pairs"
            )
        points = [
            [
                _num({"x": q[0]}, "x", f"{where}.waypoints[{i}]"),
                _num({"y": q[1]}, "y", f"{where}.waypoints[{i}]"),
            ]
            for i, q in enumerate(wps)
        ]
        first = p.get("first", "left")
        if first not in ("left", "right"):
            raise SceneError(f"{where}.first: expected 'left' or 'right', got {first!r}")
        try:
            step_length = _num(p, "step_length", where)
            walk = walk_plan(
                points,
                step_length=step_length,
                step_width=_num(p, "step_width", where),
                t_ds=_num(p, "t_ds", where),
                t_ss=_num(p, "t_ss", where),
                heights=world,
                first=first,
                final_stand=_num(p, "final_stand", where, 1.0),
                t_init=_num(p, "t_init", where, 1.0),
                max_footsteps=limit,
            )
        except FapaError as exc:
            raise SceneError(f"{where}: {exc}") from exc
        return snap_walk(walk, world, robot, max_move=step_length)


def _max_footsteps(p: dict[str, Any], where: str) -> int:
    if "max_footsteps" not in p:
        return MAX_FOOTSTEPS
    return checks.integer(
        p["max_footsteps"], f"{where}.max_footsteps", 3, FOOTSTEPS_LIMIT, error=SceneError
    )


def _explicit_plan(p: dict[str, Any], world: World, where: str, limit: int) -> Plan:
    raw = p["footsteps"]
    if not isinstance(raw, list):
        raise SceneError(f"{where}.footsteps: expected an array of tables ([[plan.footsteps]])")
    if not 3 <= len(raw) <= limit:
        raise SceneError(
            f"{where}.footsteps: needs 3 to {limit} entries (max_footsteps), got {len(raw)}"
        )
    steps = []
    for w, f in checks.tables(raw, f"{where} footsteps", _STEP_FIELDS, SceneError):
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
        t_ds, t_ss = (
            checks.number(f.get(k, 0.0), f"{w}.{k}", *_STEP_TIMES[:2], error=SceneError)
            for k in ("t_ds", "t_ss")
        )
        steps.append(
            Footstep(x, y, _num({"z": z}, "z", w), _num(f, "theta", w, 0.0), t_ds, t_ss, side)
        )
    return Plan(tuple(steps), _num(p, "t_init", where, 1.0))


def _num(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    return checks.field(table, key, where, _RANGES, SceneError, default)


def available_scenes() -> list[tuple[str, str]]:
    """(name, description) of every shipped scene."""
    out = []
    for path in sorted(scenes_dir().glob("*.toml")):
        try:
            desc = str(checks.read_toml(path, "scene file", SceneError)[0].get("description", ""))
        except SceneError:
            desc = "(unreadable)"
        out.append((path.stem, desc))
    return out


def scene_path(name_or_path: str | Path) -> Path:
    """The file of a shipped scene name, or the path given.

    Raises:
        SceneError: an empty name, or an unknown name (lists the shipped scenes).
    """
    text = str(name_or_path)
    if not text.strip():
        raise SceneError("empty scene name; give a shipped scene or a path to a .toml file")
    world = generated_world(text)
    if world is not None:  # drawn in memory: no file
        return Path(f"{world[0]}-{world[1]}.toml")
    path = Path(text)
    if path.suffix != ".toml" and "/" not in text and "\\" not in text:
        path = scenes_dir() / f"{text}.toml"
        if len(text) > 200 or not path.is_file():
            names = ", ".join(n for n, _ in available_scenes())
            raise SceneError(
                f"unknown scene {text!r}; available: {names} (or give a path to a .toml file)"
            )
    return path


WORLD_PREFIX = "world:"
"""A scene named ``world:KIND:SEED`` is the generated world of that kind and seed."""


def generated_world(name: str) -> tuple[str, int] | None:
    """(kind, seed) of a ``world:KIND:SEED`` scene name, else None.

    Raises:
        SceneError: a ``world:`` name that is not ``world:KIND:SEED``.
    """
    if not name.startswith(WORLD_PREFIX):
        return None
    kind, _, seed = name[len(WORLD_PREFIX) :].partition(":")
    if not kind or not seed.isdigit():
        raise SceneError(f"scene {name!r}: a generated world is named world:KIND:SEED")
    return kind, int(seed)


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a shipped scene by name, a scene file by path, or a generated world.

    ``world:KIND:SEED`` is drawn by :func:`fapa.worlds.generate` (the same
    world ``fapa world KIND --seed SEED`` writes), in memory.

    Raises:
        SceneError: unknown name (lists the shipped scenes), unreadable file, or
            a malformed field (names the file and the field).
    """
    world = generated_world(str(name_or_path))
    if world is not None:
        from fapa.worlds import generate

        try:
            text = generate(world[0], world[1]).to_toml()
        except InputError as exc:
            raise SceneError(f"scene {name_or_path!r}: {exc}") from exc
        path = Path(f"{world[0]}-{world[1]}.toml")
        data = checks.tomllib.loads(text)
    else:
        path = scene_path(name_or_path)
        data, _ = checks.read_toml(path, "scene file", SceneError)
    checks.known_fields(data, _TOP_FIELDS, path.name, SceneError)
    raw_blocks = data.get("blocks")
    if not isinstance(raw_blocks, list) or not 1 <= len(raw_blocks) <= MAX_BLOCKS:
        raise SceneError(
            f"{path.name}: 'blocks' must be an array of 1 to {MAX_BLOCKS} tables ([[blocks]])"
        )
    blocks = []
    for where, b in checks.tables(raw_blocks, f"{path.name} blocks", _BLOCK_FIELDS, SceneError):
        vals = {k: _num(b, k, where, 0.0 if k == "yaw" else None) for k in _BLOCK_FIELDS}
        blocks.append(Block(**vals))
    plan = data.get("plan")
    if not isinstance(plan, dict):
        raise SceneError(f"{path.name}: missing [plan] table")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SceneError(f"{path.name}: description: expected a string, got {description!r}")
    return Scene(
        name=path.stem,
        description=description,
        path=path,
        blocks=tuple(blocks),
        plan=plan,
    )
