"""Snapping a generated walk onto the patches: footsteps that miss move within (12).

The ``walk`` generator places footsteps at fixed arc length and never looks at
the patches. :func:`snap_walk` keeps every footstep that lies on a patch at its
height and in the kinematic region of the footstep before it, unchanged; one
that does not moves to the nearest point of (reduced patch shrunk by the
margin) ∩ (kinematic region of the previous footstep) over the patches within
the height bounds (those at its own height first), and takes that patch's
height, if that point is within ``max_move`` (the step length). Moving a
footstep can push the next one out of its region: it is then moved in turn.
When no such point exists it refuses, naming the footstep and how far it
misses, and points at the planner.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fapa.errors import PlanError
from fapa.plan import Footstep, Plan, kinematic_margin
from fapa.planner.regions import clip, kinematic_halfplanes, nearest_points, shrunk_patch
from fapa.robot import RobotParams
from fapa.world import World

_KIN_TOL = 1e-6
"""The kinematic region is tightened by this much so moved footsteps pass validation [m]."""

_HINT = 'use [plan] generator = "planner" with a goal instead'


def snap_walk(
    plan: Plan, world: World, robot: RobotParams, max_move: float, margin: float = 0.001
) -> Plan:
    """The plan with its footsteps that miss their patch moved onto one (see the module).

    Args:
        plan: a plan from the ``walk`` generator.
        world: the world whose patches the footsteps must lie on.
        robot: gait bounds (kinematic region and height bounds).
        max_move: a footstep moves by at most this much (the walk's step length) [m].
        margin: a moved footstep lies this far inside its reduced patch [m].

    Raises:
        PlanError: a footstep cannot be moved onto a patch within the bounds.
    """
    steps = list(plan.steps)
    for j in (0, 1):
        f = steps[j]
        if world.patch_at((f.x, f.y), z=f.z) is None:
            raise PlanError(
                f"walk generator: initial footstep {j} at ({f.x:.3f}, {f.y:.3f}, {f.z:.3f}) is not "
                f"on any patch (misses the nearest by {_miss(world, f):.3f} m); move the first "
                f"waypoint or {_HINT}"
            )
    for j in range(1, len(steps)):
        prev, f = steps[j - 1], steps[j]
        on_patch = world.patch_at((f.x, f.y), z=f.z) is not None
        if on_patch and kinematic_margin(prev, f, robot) >= 0.0:
            continue
        moved = _move(prev, f, world, robot, margin)
        if moved is None or np.hypot(moved.x - f.x, moved.y - f.y) > max_move:
            if on_patch:
                why = f"is outside the kinematic region of footstep {j - 1} by "
                why += f"{-kinematic_margin(prev, f, robot):.3f} m"
            else:
                why = f"is not on any patch (misses the nearest by {_miss(world, f):.3f} m)"
            raise PlanError(
                f"walk generator: footstep {j} at ({f.x:.3f}, {f.y:.3f}, {f.z:.3f}) {why} and no "
                f"patch point within the kinematic bounds of footstep {j - 1} lies within "
                f"{max_move:.3f} m of it; {_HINT}"
            )
        steps[j] = moved
    if steps == list(plan.steps):
        return plan
    return Plan(tuple(steps), plan.t_init)


def _move(
    prev: Footstep, f: Footstep, world: World, robot: RobotParams, margin: float
) -> Footstep | None:
    """f moved to the nearest admissible point after ``prev``, or None.

    A patch at f's own height (the block under it) is preferred to the others.
    """
    b = robot.bounds
    A, bk = kinematic_halfplanes(prev, robot, _KIN_TOL)
    best: tuple[bool, float, Footstep] | None = None
    target = np.array([[f.x, f.y]])
    for patch in world.patches:
        if not b.dz.contains(patch.z - prev.z):
            continue
        region = clip(shrunk_patch(patch, margin), A, bk)
        if not len(region):
            continue
        q, dist = nearest_points(region, target)
        rank = (abs(patch.z - f.z) > 1e-3, float(dist[0]))
        if best is None or rank < best[:2]:
            moved = replace(f, x=float(q[0, 0]), y=float(q[0, 1]), z=patch.z)
            best = (*rank, moved)
    return None if best is None else best[2]


def _miss(world: World, f: Footstep) -> float:
    """Distance from f to the nearest reduced patch at its height (any height if none) [m]."""
    patches = [p for p in world.patches if abs(p.z - f.z) <= 1e-3] or list(world.patches)
    target = np.array([[f.x, f.y]])
    return min(float(nearest_points(p.vertices, target)[1][0]) for p in patches)
