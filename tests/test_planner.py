"""Footstep planner (fapa.planner): valid plans, refusals, determinism, walk snapping."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from fapa.cli import main
from fapa.errors import NoPlanError, PlanError, SceneError
from fapa.plan import Plan, kinematic_margin, rotation, validate_plan, walk_plan
from fapa.planner import FootstepPlanner, PlannerParams, Pose, plan_footsteps
from fapa.planner.regions import riser_edges
from fapa.planner.table import robot_params
from fapa.robot import RobotParams, load_robot
from fapa.scene import Scene, available_scenes, load_scene
from fapa.world import Block, World, build_world
from fapa.worlds import KINDS, generate

ROBOTS = ("template", "talos")


def _world(blocks: tuple[Block, ...] | list[Block], robot: RobotParams) -> World:
    b = robot.bounds
    return build_world(blocks, robot.foot_radius, b.dz.low, b.dz.high)


def _scene(tmp_path: Path, blocks: str, plan: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(f'description = "test"\n{blocks}\n[plan]\n{plan}\n')
    return path


GAP_BLOCKS = """
[[blocks]]
x = 0.0
y = 0.0
lx = 1.5
ly = 1.5
z = 0.0

[[blocks]]
x = 2.3
y = 0.0
lx = 1.5
ly = 1.5
z = 0.0
"""
"""Two platforms 0.8 m apart: wider than any step of either robot."""


SHIPPED = [(r, name) for r in ROBOTS for name, _ in available_scenes()]
"""Every (robot, shipped scene) pair."""


def _shipped(robot_name: str, scene_name: str) -> tuple[RobotParams, Scene, World, Plan]:
    """The robot, the shipped scene, and the world and plan the scene builds for it."""
    robot = load_robot(robot_name)
    scene = load_scene(scene_name)
    world, plan = scene.build(robot)
    return robot, scene, world, plan


@pytest.mark.parametrize(("robot_name", "scene_name"), SHIPPED)
def test_shipped_scenes_plan_valid_and_fast_enough_to_reach_their_goal(
    robot_name: str, scene_name: str
) -> None:
    robot, scene, world, _ = _shipped(robot_name, scene_name)
    x, y = scene.plan["waypoints"][-1]
    plan = plan_footsteps(world, robot, Pose(0.0, 0.0, 0.0), Pose(x, y))
    validate_plan(plan, world, robot)
    mid = 0.5 * (plan.steps[-1].position + plan.steps[-2].position)
    assert math.hypot(mid[0] - x, mid[1] - y) <= PlannerParams().goal_tolerance
    # No more footsteps than the walk generator's nominal steps need.
    assert len(plan.steps) <= math.ceil(math.hypot(x, y) / 0.25) + 4


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_footsteps_keep_the_margin_inside_their_patch_and_the_bounds(robot_name: str) -> None:
    """Property over randomized worlds: every footstep in its reduced patch with the margin."""
    robot = load_robot(robot_name)
    params = PlannerParams(margin=0.004)
    rng = np.random.default_rng(7)
    kinds = list(KINDS)
    for seed in range(24):
        kind = kinds[seed % len(kinds)]
        overrides = {"rise": float(rng.uniform(0.02, 0.07))}
        if kind in ("stairs-up", "stairs-down", "up-down", "turning-stairs"):
            overrides["depth"] = float(rng.uniform(0.4, 0.6))
        g = generate(kind, seed, overrides)
        world = _world(g.blocks, robot)
        plan = plan_footsteps(world, robot, Pose(*g.start), Pose(*g.goal), params=params)
        for j, f in enumerate(plan.steps[2:], start=2):
            patch = world.patch_at((f.x, f.y), z=f.z)
            assert patch is not None, (kind, seed, j)
            assert patch.margin((f.x, f.y)) >= params.margin - 1e-9, (kind, seed, j)
            prev = plan.steps[j - 1]
            assert kinematic_margin(prev, f, robot) >= 0.0
            b = robot.bounds
            assert b.dz.contains(f.z - prev.z, 1e-9)
            assert b.dtheta.contains(f.theta - prev.theta, 1e-9)


def test_plan_is_deterministic(template: RobotParams) -> None:
    g = generate("stepping-stones", 3)
    world = _world(g.blocks, template)
    a = plan_footsteps(world, template, Pose(*g.start), Pose(*g.goal))
    b = FootstepPlanner(_world(g.blocks, template), template, PlannerParams()).plan(
        Pose(*g.start), Pose(*g.goal)
    )
    assert a.steps == b.steps


def test_goal_yaw_and_via_point_are_honoured(template: RobotParams) -> None:
    world = _world([Block(1.5, 0.0, 5.0, 4.0, 0.0)], template)
    plan = plan_footsteps(
        world, template, Pose(0.0, 0.0, 0.0), Pose(2.5, 0.0, 0.6), via=[Pose(1.2, 0.8)]
    )
    last = plan.steps[-1]
    assert abs(last.theta - 0.6) <= PlannerParams().yaw_tolerance + 1e-9
    centres = [
        0.5 * (f.position + g.position) for f, g in zip(plan.steps, plan.steps[1:], strict=False)
    ]
    nearest = min(math.hypot(c[0] - 1.2, c[1] - 0.8) for c in centres)
    # The midpoint of consecutive feet comes within the via tolerance plus half a step.
    assert nearest <= PlannerParams().via_tolerance + 0.15


def test_costs_prefer_less_height_change(template: RobotParams) -> None:
    """A low route round a raised block is taken when height costs, not when it is free."""
    blocks = [Block(1.5, 0.0, 5.0, 3.0, 0.0), Block(1.5, 0.0, 1.2, 0.5, 0.08)]
    world = _world(blocks, template)
    start, goal = Pose(0.0, 0.0, 0.0), Pose(3.0, 0.0)
    over = plan_footsteps(world, template, start, goal, params=PlannerParams(w_height=0.0))
    assert any(f.z > 0.0 for f in over.steps)
    flat = plan_footsteps(world, template, start, goal, params=PlannerParams(w_height=100.0))
    assert all(f.z == 0.0 for f in flat.steps)


def test_world_without_route_is_refused_at_once(template: RobotParams) -> None:
    blocks = [Block(0.0, 0.0, 1.5, 1.5, 0.0), Block(2.3, 0.0, 1.5, 1.5, 0.0)]
    with pytest.raises(NoPlanError, match="no route") as info:
        plan_footsteps(_world(blocks, template), template, Pose(0.0, 0.0, 0.0), Pose(2.3, 0.0))
    assert "longest step" in str(info.value) and "\n" not in str(info.value)


def test_search_limits_end_the_search_with_a_reason(template: RobotParams) -> None:
    g = generate("up-down", 0)
    world = _world(g.blocks, template)
    with pytest.raises(NoPlanError, match="within 5 expansions"):
        plan_footsteps(
            world, template, Pose(*g.start), Pose(*g.goal), params=PlannerParams(max_expansions=5)
        )
    with pytest.raises(NoPlanError, match="time limit"):
        plan_footsteps(
            world, template, Pose(*g.start), Pose(*g.goal), params=PlannerParams(time_limit=1e-6)
        )


def test_bad_start_goal_and_timing_are_refused(template: RobotParams) -> None:
    world = _world([Block(0.0, 0.0, 2.0, 2.0, 0.0)], template)
    with pytest.raises(PlanError, match="start's left foot"):
        plan_footsteps(world, template, Pose(5.0, 0.0, 0.0), Pose(0.5, 0.0))
    with pytest.raises(NoPlanError, match="no patch lies within"):
        plan_footsteps(world, template, Pose(0.0, 0.0, 0.0), Pose(4.0, 0.0))
    with pytest.raises(PlanError, match=r"t_ss = 0.9 s outside"):
        plan_footsteps(
            world, template, Pose(0.0, 0.0, 0.0), Pose(0.5, 0.0), params=PlannerParams(t_ss=0.9)
        )


def test_scene_generator_planner(tmp_path: Path, template: RobotParams) -> None:
    blocks = "[[blocks]]\nx = 1.0\ny = 0.0\nlx = 4.0\nly = 2.0\nz = 0.0\n"
    path = _scene(tmp_path, blocks, 'generator = "planner"\ngoal = [2.0, 0.0]\nt_ss = 0.55')
    _, plan = load_scene(path).build(template)
    assert isinstance(plan, Plan) and all(f.t_ss == 0.55 for f in plan.steps[1:-1])
    bad = _scene(tmp_path, blocks, 'generator = "planner"\ngoal = [2.0, 0.0]\nstep_lenght = 0.2')
    with pytest.raises(SceneError, match="step_lenght.*valid: .*step_length"):
        load_scene(bad).build(template)
    with pytest.raises(SceneError, match="needs goal"):
        load_scene(_scene(tmp_path, blocks, 'generator = "planner"')).build(template)
    with pytest.raises(SceneError, match="goal: expected"):
        load_scene(_scene(tmp_path, blocks, 'generator = "planner"\ngoal = [1]')).build(template)


def test_cli_run_refuses_a_world_without_route(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _scene(tmp_path, GAP_BLOCKS, 'generator = "planner"\ngoal = [2.3, 0.0]')
    code = main(["run", "--scene", str(path), "--plant", "template", "--no-rrd", "--no-push"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and "no route" in err and "Traceback" not in err


# -- the walk generator's snapping ---------------------------------------------------


def _walk(scene: Scene, world: World) -> Plan:
    p = scene.plan
    return walk_plan(
        p["waypoints"],
        p["step_length"],
        p["step_width"],
        p["t_ds"],
        p["t_ss"],
        heights=world,
        first=p.get("first", "left"),
        final_stand=p.get("final_stand", 1.0),
        t_init=p.get("t_init", 1.0),
    )


@pytest.mark.parametrize(("robot_name", "scene_name"), SHIPPED)
def test_shipped_walk_scenes_are_unchanged(robot_name: str, scene_name: str) -> None:
    """Every footstep of a shipped scene is where the walk generator puts it."""
    _, scene, world, plan = _shipped(robot_name, scene_name)
    assert plan.steps == _walk(scene, world).steps


def _rotated(name: str, yaw: float) -> Scene:
    """A shipped scene turned by yaw, its waypoints rounded to 4 decimals."""
    sc = load_scene(name)
    c, s = math.cos(yaw), math.sin(yaw)
    blocks = tuple(
        Block(c * b.x - s * b.y, s * b.x + c * b.y, b.lx, b.ly, b.z, b.yaw + yaw) for b in sc.blocks
    )
    plan = dict(sc.plan)
    plan["waypoints"] = [
        [round(c * x - s * y, 4), round(s * x + c * y, 4)] for x, y in plan["waypoints"]
    ]
    return replace(sc, blocks=blocks, plan=plan)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_walk_footsteps_that_miss_move_onto_a_patch(robot_name: str) -> None:
    robot = load_robot(robot_name)
    scene = _rotated("stairs", 0.4)
    world = _world(scene.blocks, robot)
    raw = _walk(scene, world)
    with pytest.raises(PlanError, match="not on any patch"):
        validate_plan(raw, world, robot)
    _, plan = scene.build(robot)
    validate_plan(plan, world, robot)
    moved = [j for j, (a, b) in enumerate(zip(raw.steps, plan.steps, strict=True)) if a != b]
    assert moved and len(moved) < len(plan.steps)
    for j, (a, b) in enumerate(zip(raw.steps, plan.steps, strict=True)):
        assert (a.theta, a.side, a.t_ds, a.t_ss) == (b.theta, b.side, b.t_ds, b.t_ss)
        if j not in moved:
            assert a == b


def test_walk_refuses_a_footstep_it_cannot_move(template: RobotParams) -> None:
    """A 0.8 m gap: the footstep over it names how far it misses and points at the planner."""
    blocks = (Block(0.0, 0.0, 1.5, 1.5, 0.0), Block(2.3, 0.0, 1.5, 1.5, 0.0))
    plan = {
        "generator": "walk",
        "waypoints": [[0.0, 0.0], [2.3, 0.0]],
        "step_length": 0.25,
        "step_width": 0.2,
        "t_ds": 0.4,
        "t_ss": 0.6,
    }
    scene = Scene("gap", "", Path("gap.toml"), blocks, plan)
    with pytest.raises(
        PlanError, match=r"footstep 5 .* not on any patch \(misses the nearest by 0\.2"
    ) as info:
        scene.build(template)
    assert 'generator = "planner"' in str(info.value)


def test_clipping_through_a_vertex_leaves_no_zero_length_edge() -> None:
    from fapa.planner.regions import clip, halfplanes, nearest_points

    rng = np.random.default_rng(0)
    for _ in range(200):
        th = rng.uniform(0.0, 2.0 * math.pi)
        c, s = math.cos(th), math.sin(th)
        square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) @ np.array(
            [[c, -s], [s, c]]
        ).T + rng.uniform(-1.0, 1.0, 2)
        # A line through a corner: rounding can put that corner on both sides of it.
        phi = rng.uniform(0.0, 2.0 * math.pi)
        a = np.array([[math.cos(phi), math.sin(phi)]])
        poly = clip(square, a, a @ square[1])
        if not len(poly):
            continue
        assert np.min(np.linalg.norm(poly - np.roll(poly, 1, axis=0), axis=1)) > 1e-12
        assert np.all(np.isfinite(halfplanes(poly)[0]))
        q, d = nearest_points(poly, np.array([[5.0, 5.0]]))
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(d))


def _planned_yaws(robot: RobotParams) -> np.ndarray:
    scene = load_scene("world:stairs-up:0")
    _, plan = scene.build(robot)
    return np.array([f.theta for f in plan.steps])


def _turns(robot: RobotParams) -> int:
    """Yaw changes of more than 0.05 rad between consecutive footsteps."""
    return int(np.sum(np.abs(np.diff(_planned_yaws(robot))) > 0.05))


def test_a_robots_planner_table_sets_its_defaults():
    talos = load_robot("talos")
    assert talos.extra["planner"]["w_yaw"] == 3.0
    # at the template's yaw weight the planner turns a foot and back on alternate steps
    light = replace(talos, extra={**talos.extra, "planner": {"w_yaw": 1.0}})
    assert _turns(light) >= 6
    assert _turns(talos) <= 2


def test_a_robots_planner_table_is_checked():
    talos = load_robot("talos")
    bad = replace(talos, extra={**talos.extra, "planner": {"w_yow": 3.0}})
    with pytest.raises(SceneError, match=r"robot.toml \[planner\]: unknown field.*w_yaw"):
        load_scene("world:stairs-up:0").build(bad)


def test_the_patch_edge_toward_a_higher_block_is_a_riser_and_the_drop_is_not() -> None:
    robot = load_robot("talos")
    world = _world([Block(0.0, 0.0, 1.0, 1.0, 0.0), Block(1.0, 0.0, 1.0, 1.0, 0.05)], robot)
    low, high = (world.patch_at(p) for p in ((0.0, 0.0), (1.0, 0.0)))
    assert low is not None and high is not None
    low_risers, high_risers = riser_edges(low, world), riser_edges(high, world)
    # the low patch's riser edge faces +x (toward the higher block); the high one has none
    assert low_risers.sum() == 1
    np.testing.assert_allclose(low.A[low_risers][0], [1.0, 0.0], atol=1e-9)
    assert not high_risers.any()


@pytest.mark.parametrize("kind", ["stairs-up", "stairs-down", "up-down", "turning-stairs"])
def test_soles_keep_the_riser_clearance_from_higher_terrain_at_their_yaw(kind: str) -> None:
    """Property over seeds: each planned sole rectangle stays riser_clearance off higher blocks."""
    robot = load_robot("talos")
    params = PlannerParams()
    half = np.array([0.5 * robot.foot_length, 0.5 * robot.foot_width])
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    for seed in range(3):
        g = generate(kind, seed)
        world = _world(g.blocks, robot)
        plan = plan_footsteps(world, robot, Pose(*g.start), Pose(*g.goal), params=params)
        for j, f in enumerate(plan.steps):
            sole = Polygon(corners @ rotation(f.theta).T + [f.x, f.y])
            higher = [Polygon(b.corners()) for b in world.blocks if b.z > f.z + 1e-3]
            gap = min((sole.distance(h) for h in higher), default=math.inf)
            assert gap >= params.riser_clearance - 1e-4, (kind, seed, j, gap)


def test_the_turn_per_footstep_keeps_to_max_turn() -> None:
    robot = load_robot("template")
    g = generate("turning-stairs", 1)
    world = _world(g.blocks, robot)
    params = PlannerParams(max_turn=0.1)
    plan = plan_footsteps(world, robot, Pose(*g.start), Pose(*g.goal), params=params)
    turns = np.abs(np.diff([f.theta for f in plan.steps]))
    assert turns.max() <= 0.1 + 1e-9
    free = plan_footsteps(world, robot, Pose(*g.start), Pose(*g.goal))
    assert np.abs(np.diff([f.theta for f in free.steps])).max() > 0.1


def test_the_heading_cost_keeps_the_feet_closer_to_the_heading() -> None:
    """On a straight staircase, Talos' w_heading keeps the yaws nearer the walk's heading."""
    robot = load_robot("talos")
    g = generate("stairs-up", 1)
    world = _world(g.blocks, robot)
    params = robot_params(robot)
    assert params.w_heading > 0.0

    def off_heading(p: PlannerParams) -> float:
        plan = plan_footsteps(world, robot, Pose(*g.start), Pose(*g.goal), params=p)
        return max(abs(f.theta - g.start[2]) for f in plan.steps)

    free = off_heading(replace(params, w_heading=0.0, max_turn=math.inf))
    assert off_heading(params) < free
