"""Generated worlds: random stairs, heights and stepping stones as scene files for the planner.

Each kind (:data:`KINDS`) builds blocks in a local frame where the robot starts
at the origin facing +x on a landing and walks to a goal on a landing at the
far end; the whole world is then turned by a heading drawn in [-yaw, yaw].
The seed draws everything that varies (heading, each stair's rise and depth,
each cell's height, each stone's offset); the parameters set the nominal
values and ranges. The defaults are walkable by a Talos-sized robot (foot
radius 0.124 m, steps up to 0.25 m forward and 0.10 m up or down, 0.16 m to
0.35 m apart, 0.2 m nominal): every step between two patches crosses at least
twice the foot radius, so treads, cells and stones are at least 0.35 m deep.
Stepping stones ask for feet at least twice the foot radius plus the rows'
``spread`` apart (each sole centre a foot radius inside its stone's inner
edge): the rows touch by default (0.25 m for Talos instead of 0.30 m with a
0.05 m spread, which made its stance sway and twist on the stones).

:func:`write_scene` writes the scene file (blocks and a ``planner`` goal)
atomically: a temporary file in the same folder, then :func:`os.replace`.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal, NamedTuple, get_args

import numpy as np

from fapa.errors import InputError
from fapa.world import Block

KindName = Literal[
    "stairs-up", "stairs-down", "up-down", "turning-stairs", "random-heights", "stepping-stones"
]

_DECIMALS = 6
"""Decimals of every length [m] and angle [rad] of a generated world."""

Layout = tuple[list[Block], tuple[float, float, float]]
"""Blocks and the goal (x, y, θ) in a kind's local frame [m, m, rad]."""

Domain = Literal["count", "length", "fraction", "non-negative"]
"""The values a parameter takes: a positive integer, a length > 0 [m], a
fraction in [0, 1), or any value >= 0."""


class Param(NamedTuple):
    """A parameter of a kind of world.

    Attributes:
        default: its value when not given.
        doc: one line, with its unit.
        domain: the values it takes.
    """

    default: float
    doc: str
    domain: Domain = "non-negative"


@dataclass(frozen=True)
class GeneratedWorld:
    """A generated world: terrain, start and goal.

    Attributes:
        kind: the kind's name.
        seed: the seed it was drawn with.
        params: every parameter's value (defaults and overrides).
        blocks: the terrain.
        start: (x, y, θ) of the feet's midpoint at the start [m, m, rad].
        goal: (x, y, θ) of the feet's midpoint at the goal [m, m, rad].
    """

    kind: str
    seed: int
    params: dict[str, float]
    blocks: tuple[Block, ...]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]

    def to_toml(self) -> str:
        """The scene file's text."""
        args = " ".join(f"--param {k}={v:g}" for k, v in sorted(self.params.items()))
        lines = [
            f"# fapa world {self.kind} --seed {self.seed} {args}",
            f'description = "Generated {self.kind} world (seed {self.seed}), planned to its goal"',
            "",
        ]
        for b in self.blocks:
            lines += ["[[blocks]]"]
            lines += [f"{k} = {_fmt(getattr(b, k))}" for k in ("x", "y", "lx", "ly", "z", "yaw")]
            lines += [""]
        lines += [
            "[plan]",
            'generator = "planner"',
            f"start = [{', '.join(_fmt(v) for v in self.start)}]",
            f"goal = [{', '.join(_fmt(v) for v in self.goal)}]",
        ]
        return "\n".join(lines) + "\n"


def _fmt(v: float) -> str:
    if float(v).is_integer() and abs(v) < 1e9:
        return f"{float(v):.1f}"
    return repr(round(float(v), _DECIMALS))


class _Kind:
    """A kind of world: parameters with defaults and a layout in the local frame."""

    name: ClassVar[str]
    description: ClassVar[str]
    params: ClassVar[dict[str, Param]]
    """The parameters by name."""

    @property
    def defaults(self) -> dict[str, float]:
        """Each parameter's default."""
        return {k: param.default for k, param in self.params.items()}

    @property
    def docs(self) -> dict[str, str]:
        """Each parameter's description."""
        return {k: param.doc for k, param in self.params.items()}

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        """Blocks and the goal (x, y, θ) in the local frame (start at the origin facing +x)."""
        raise NotImplementedError

    def check(self, p: dict[str, float]) -> None:
        """Refuse values outside their parameter's domain (names the parameter)."""
        for k, v in p.items():
            domain = self.params[k].domain
            if domain == "count" and (v != int(v) or v < 1):
                raise InputError(f"world {self.name}: {k} must be a positive integer, got {v}")
            if domain == "fraction" and not 0.0 <= v < 1.0:
                raise InputError(f"world {self.name}: {k} must lie in [0, 1), got {v}")
            if v < 0.0:
                raise InputError(f"world {self.name}: {k} must be >= 0, got {v}")
            if domain == "length" and v <= 0.0:
                raise InputError(f"world {self.name}: {k} must be > 0, got {v}")


_ENDS = {
    "landing": Param(1.0, "length of the start and end landings [m]", "length"),
    "yaw": Param(0.5, "the world's heading is drawn in [-yaw, yaw] [rad]"),
}
"""The parameters every kind has: the landings at both ends and the heading range."""
_OVERLAP = 1e-3
"""Every block is this much longer and wider than its layout [m]: neighbours overlap
(the higher covers) instead of touching, which the polygon operations of
:func:`fapa.world.build_world` can turn into slivers or lose."""

_START_EDGE = 0.35
"""Distance from the start to the end of the start landing [m]."""


def _level(s0: float, s1: float, width: float, z: float, y: float = 0.0) -> Block:
    """A block covering [s0, s1] along x, ``width`` wide about y, top at z."""
    return Block(0.5 * (s0 + s1), y, s1 - s0, width, z)


def _profile(p: dict[str, float], heights: list[float], depths: list[float]) -> Layout:
    """Start landing, one tread per (height, depth), end landing at the last height."""
    w, land = p["width"], p["landing"]
    blocks = [_level(_START_EDGE - land, _START_EDGE, w, heights[0])]
    s = _START_EDGE
    for z, d in zip(heights[1:-1], depths, strict=False):
        blocks.append(_level(s, s + d, w, z))
        s += d
    blocks.append(_level(s, s + land, w, heights[-1]))
    return blocks, (s + 0.5 * land, 0.0, 0.0)


def _draws(rng: np.random.Generator, nominal: float, jitter: float, n: int) -> list[float]:
    return [float(v) for v in nominal * (1.0 + jitter * rng.uniform(-1.0, 1.0, n))]


def _stair_draws(p: dict[str, float], rng: np.random.Generator) -> tuple[list[float], list[float]]:
    """The rises of ``count`` stairs and the depths between them, drawn around the nominal."""
    n = int(p["count"])
    return _draws(rng, p["rise"], p["jitter"], n), _draws(rng, p["depth"], p["jitter"], n - 1)


class _Stairs(_Kind):
    """A kind of staircase: count, rise, depth, width and jitter of its stairs."""

    params: ClassVar[dict[str, Param]] = {
        "count": Param(5, "number of stairs", "count"),
        "rise": Param(0.05, "nominal rise of a stair [m]"),
        "depth": Param(0.45, "nominal depth of a tread [m]", "length"),
        "width": Param(1.5, "width of the staircase [m]", "length"),
        "jitter": Param(
            0.2, "each rise and depth is drawn within ±jitter of nominal (fraction)", "fraction"
        ),
        **_ENDS,
    }


def _with_defaults(params: dict[str, Param], **changes: float | Param) -> dict[str, Param]:
    """``params`` with some defaults changed (description and domain kept) and new ones added.

    A change is a default (an existing parameter) or a :class:`Param` (a new one).
    """
    out = dict(params)
    for k, v in changes.items():
        out[k] = v if isinstance(v, Param) else params[k]._replace(default=float(v))
    return out


class StairsUp(_Stairs):
    name = "stairs-up"
    description = "a straight staircase up, landings at both ends"

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        rises, depths = _stair_draws(p, rng)
        return _profile(p, [0.0, *np.cumsum(rises).tolist()], depths)


class StairsDown(_Stairs):
    name = "stairs-down"
    description = "a straight staircase down from a platform"

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        rises, depths = _stair_draws(p, rng)
        total = float(np.sum(rises))
        return _profile(p, [total, *(total - np.cumsum(rises)).tolist()], depths)


class UpDown(_Stairs):
    name = "up-down"
    description = "stairs up to a platform and down the other side"
    params = _with_defaults(_Stairs.params, top=Param(1.0, "length of the top platform [m]"))

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        n = int(p["count"])
        up = np.cumsum(_draws(rng, p["rise"], p["jitter"], n))
        down = up[-1] - np.cumsum(_draws(rng, p["rise"], p["jitter"], n))
        depths = _draws(rng, p["depth"], p["jitter"], 2 * n - 1)
        depths[n - 1] = p["top"]
        return _profile(p, [0.0, *up.tolist(), *down.tolist()], depths)


class TurningStairs(_Stairs):
    name = "turning-stairs"
    description = "a staircase up that turns by `turn` per stair, left or right (seeded)"
    params = _with_defaults(
        _Stairs.params, count=6, depth=0.5, turn=Param(0.12, "heading change per stair [rad]")
    )

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        n, w, land = int(p["count"]), p["width"], p["landing"]
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        rises = _draws(rng, p["rise"], p["jitter"], n)
        depths = _draws(rng, p["depth"], p["jitter"], n - 1) + [land]
        # Each tread reaches on under the next (higher) one, which covers the
        # wedge its turn would leave open.
        under = 0.5 * w * math.tan(abs(p["turn"])) + 0.3
        blocks = [_level(_START_EDGE - land, _START_EDGE + under, w, 0.0)]
        c, heading, z = np.array([_START_EDGE, 0.0]), 0.0, 0.0
        for k in range(n):
            heading += sign * p["turn"]
            z += rises[k]
            d = depths[k]
            ext = d + (under if k < n - 1 else 0.0)
            u = np.array([math.cos(heading), math.sin(heading)])
            mid = c + 0.5 * ext * u
            blocks.append(Block(float(mid[0]), float(mid[1]), ext, w, z, heading))
            if k < n - 1:
                c = c + d * u
        goal = c + 0.5 * land * np.array([math.cos(heading), math.sin(heading)])
        return blocks, (float(goal[0]), float(goal[1]), heading)


class RandomHeights(_Kind):
    name = "random-heights"
    description = "a field of square cells of random heights"
    params: ClassVar[dict[str, Param]] = {
        "count": Param(8, "cells along the walk", "count"),
        "rows": Param(3, "cells across", "count"),
        "cell": Param(0.5, "side of a cell [m]", "length"),
        "rise": Param(0.06, "largest height difference between neighbouring cells [m]"),
        **_ENDS,
    }

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        n, rows, cell, land = int(p["count"]), int(p["rows"]), p["cell"], p["landing"]
        width = rows * cell
        # Column heights walk by ±rise/2, cells differ from their column by ±rise/4:
        # neighbours differ by at most rise.
        cols = np.cumsum(rng.uniform(-0.5, 0.5, n) * p["rise"])
        blocks = [_level(_START_EDGE - land, _START_EDGE, width, 0.0)]
        for i in range(n):
            for j in range(rows):
                z = float(cols[i] + rng.uniform(-0.25, 0.25) * p["rise"])
                s0 = _START_EDGE + i * cell
                y = (j - 0.5 * (rows - 1)) * cell
                blocks.append(_level(s0, s0 + cell, cell, z, y))
        end = _START_EDGE + n * cell
        blocks.append(_level(end, end + land, width, float(cols[-1])))
        return blocks, (end + 0.5 * land, 0.0, 0.0)


class SteppingStones(_Kind):
    name = "stepping-stones"
    description = "two staggered rows of square stones, one per foot"
    params: ClassVar[dict[str, Param]] = {
        "count": Param(6, "stones per row", "count"),
        "size": Param(0.4, "side of a stone [m]", "length"),
        "gap": Param(0.1, "gap between consecutive stones of a row [m]"),
        "spread": Param(0.0, "lateral gap between the two rows (before jitter) [m]"),
        "jitter": Param(0.02, "each stone is displaced by up to this in x and y [m]"),
        "rise": Param(0.03, "each stone's height is drawn in [-rise, rise] [m]"),
        **_ENDS,
    }

    def check(self, p: dict[str, float]) -> None:
        super().check(p)
        if p["jitter"] >= 0.5 * p["gap"] + 0.5 * p["spread"] and p["jitter"] > 0.0:
            raise InputError(
                f"world {self.name}: jitter {p['jitter']} m must be below half the gap or "
                "spread, or stones could overlap"
            )

    def layout(self, p: dict[str, float], rng: np.random.Generator) -> Layout:
        n, s, land = int(p["count"]), p["size"], p["landing"]
        pitch, y = s + p["gap"], 0.5 * (s + p["spread"])
        x0 = _START_EDGE + 0.5 * s
        blocks = [_level(_START_EDGE - land, _START_EDGE, 2.0 * s + p["spread"], 0.0)]
        for k in range(n):
            for side, dx in ((1.0, 0.0), (-1.0, 0.5 * pitch)):
                jx, jy = rng.uniform(-1.0, 1.0, 2) * p["jitter"]
                if (k == 0 and side > 0.0) or (k == n - 1 and side < 0.0):
                    jx = 0.0  # the first and last stones touch the landings
                z = float(rng.uniform(-1.0, 1.0) * p["rise"])
                cx, cy = x0 + k * pitch + dx + jx, side * y + jy
                blocks.append(Block(float(cx), float(cy), s, s, z))
        end = x0 + (n - 1) * pitch + 0.5 * pitch + 0.5 * s
        blocks.append(_level(end, end + land, 2.0 * s + p["spread"], 0.0))
        return blocks, (end + 0.5 * land, 0.0, 0.0)


KINDS: dict[str, _Kind] = {
    k.name: k()
    for k in (StairsUp, StairsDown, UpDown, TurningStairs, RandomHeights, SteppingStones)
}
"""The kinds of world by name (the names are :data:`KindName`)."""
assert set(KINDS) == set(get_args(KindName))


def kind(name: str) -> _Kind:
    """The kind called ``name``.

    Raises:
        InputError: unknown name (lists the kinds).
    """
    if name not in KINDS:
        raise InputError(f"unknown world kind {name!r}; kinds: {', '.join(KINDS)}")
    return KINDS[name]


def generate(name: str, seed: int, params: dict[str, float] | None = None) -> GeneratedWorld:
    """Draw a world of a kind for a seed, with some parameters overridden.

    Raises:
        InputError: unknown kind or parameter (lists the valid ones) or a bad value.
    """
    k = kind(name)
    given = dict(params or {})
    unknown = set(given) - set(k.defaults)
    if unknown:
        raise InputError(
            f"world {name}: unknown parameter(s) {', '.join(sorted(unknown))}; "
            f"parameters: {', '.join(k.defaults)}"
        )
    p = {key: float(v) for key, v in {**k.defaults, **given}.items()}
    k.check(p)
    rng = np.random.default_rng(seed)
    heading = float(rng.uniform(-1.0, 1.0) * p.get("yaw", 0.0))
    local, goal = k.layout(p, rng)
    c, s = math.cos(heading), math.sin(heading)
    blocks = tuple(
        Block(
            *_rounded(
                c * b.x - s * b.y,
                s * b.x + c * b.y,
                b.lx + _OVERLAP,
                b.ly + _OVERLAP,
                b.z,
                b.yaw + heading,
            )
        )
        for b in local
    )
    gx, gy, gth = goal
    return GeneratedWorld(
        kind=name,
        seed=seed,
        params=p,
        blocks=blocks,
        start=_pose(0.0, 0.0, heading),
        goal=_pose(c * gx - s * gy, s * gx + c * gy, gth + heading),
    )


def _pose(x: float, y: float, theta: float) -> tuple[float, float, float]:
    x, y, theta = _rounded(x, y, theta)
    return x, y, theta


def _rounded(*values: float) -> tuple[float, ...]:
    """Values rounded to 1e-6 (µm, µrad): what the scene file holds, exactly."""
    return tuple(round(float(v), _DECIMALS) for v in values)


def write_scene(world: GeneratedWorld, out: Path) -> Path:
    """Write the world's scene file atomically (temporary in the same folder, then replace).

    Raises:
        InputError: the folder does not exist or cannot be written.
    """
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {out}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{out.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"cannot write {out}: {exc.strerror}") from exc
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(world.to_toml())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def parse_param(spec: str) -> tuple[str, float]:
    """``NAME=VALUE`` as (name, value).

    Raises:
        InputError: not of that form or VALUE not a finite number.
    """
    name, sep, value = spec.partition("=")
    try:
        v = float(value)
    except ValueError:
        v = math.nan
    if not sep or not name or not math.isfinite(v):
        raise InputError(f"--param {spec!r}: expected NAME=VALUE with a finite number")
    return name.strip(), v
