"""A world of stepping stones where each footstep has about seven patches to choose from."""

from __future__ import annotations

from fapa.plan import Plan, validate_plan, walk_plan
from fapa.robot import RobotParams
from fapa.world import Block, World, build_world

STEP, WIDTH, LENGTH = 0.2, 0.3, 3.2


def stones(robot: RobotParams) -> tuple[World, Plan]:
    """Four rows of 0.4 × 0.3 m stones in a brick bond, three heights (no two touching alike).

    The walk (0.2 m steps, 0.3 m wide) lands on the centres of the two middle
    rows, between a start and an end platform.
    """
    blocks = [Block(-0.075, 0.0, 0.85, 1.2, 0.0), Block(LENGTH + 0.075, 0.0, 0.85, 1.2, 0.0)]
    for r in range(4):
        y = round((r - 1.5) * WIDTH, 6)
        off = STEP if r % 2 == 0 else 0.0
        for c in range(int(LENGTH / (2 * STEP)) + 2):
            x = round(off + 2 * STEP * c, 6)  # no slivers between touching stones
            if 0.35 <= x <= LENGTH - 0.3:
                blocks.append(Block(x, y, 2 * STEP, WIDTH, round(0.02 + 0.03 * ((c - r) % 3), 6)))
    b = robot.bounds
    world = build_world(blocks, robot.foot_radius, b.dz.low, b.dz.high)
    plan = walk_plan([[0.0, 0.0], [LENGTH, 0.0]], STEP, WIDTH, 0.4, 0.6, heights=world)
    validate_plan(plan, world, robot)
    return world, plan
