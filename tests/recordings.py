"""Helpers of the recording tests: a small world and plan, plausible ticks, the rerun CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from fapa.plan import Plan, walk_plan
from fapa.sim.push import Push
from fapa.telemetry import SoleFrame, TickRecord
from fapa.viz import BodyMesh
from fapa.viz.recorder import RunRecorder
from fapa.world import Block, World, build_world

FOOT_LENGTH, FOOT_WIDTH = 0.2, 0.1
FOOT_RADIUS = 0.5 * math.hypot(FOOT_LENGTH, FOOT_WIDTH)


def rerun_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """The rerun CLI shipped with the installed wheel."""
    return subprocess.run(
        [sys.executable, "-m", "rerun", *args], capture_output=True, text=True, timeout=120
    )


def rows_of(path: Path, entity: str, column: str) -> int:
    """Rows of an entity's chunks holding a column, as `rerun rrd print` lists them."""
    printed = rerun_cli("rrd", "print", "--entity", entity, str(path))
    return sum(
        int(line.split(" with ")[1].split(" rows")[0])
        for line in printed.stdout.splitlines()
        if column in line
    )


def small_world() -> World:
    return build_world(
        [Block(0.6, 0.0, 2.0, 1.2, 0.0), Block(2.1, 0.0, 1.0, 1.2, 0.05)], FOOT_RADIUS
    )


def small_plan(world: World) -> Plan:
    return walk_plan([[0.0, 0.0], [2.2, 0.0]], 0.25, 0.2, 0.1, 0.4, heights=world)


def cube(name: str, half: float, color: tuple[float, float, float, float]) -> BodyMesh:
    v = half * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return BodyMesh(name, v, np.array(faces), color)


def tick_at(t: float, plan: Plan, full_body: bool) -> TickRecord:
    """A plausible tick: the CoM drifts forward over the box centre, feet at the first footsteps."""
    box = plan.box_centres(np.array([t]))[0]
    com = box + np.array([0.02 * math.sin(t), 0.0, 0.8])
    left, right = plan.steps[0], plan.steps[1]
    swing = t > 0.3
    lift = np.array([0, 0, 0.05 if swing else 0.0])
    soles = (
        SoleFrame("left", left.position + lift, left.theta, not swing),
        SoleFrame("right", right.position, right.theta, True),
    )
    extra: dict[str, Any] = {}
    if full_body:
        extra = {
            "sole_measured": soles,
            "contact_forces": {"right": np.array([1.0, 2.0, 500.0])}
            if swing
            else {"left": np.array([0, 0, 250.0]), "right": np.array([0, 0, 250.0])},
            "tracking_error": {"com": 0.001 * t, "swing": 0.002},
            "estimation_error": {"capture_point": 0.003, "com_velocity": 0.01},
            "body_positions": np.array([com, com + np.array([0, 0, 0.3])]),
            "body_quaternions": np.array([[0, 0, 0, 1.0], [0, 0, math.sin(t), math.cos(t)]]),
        }
    return TickRecord(
        t=t,
        com=com,
        com_velocity=np.array([0.1, 0.0, 0.0]),
        zmp=box.copy(),
        capture_point=com + np.array([0.03, 0, 0]),
        box_centre=box,
        box_size=np.array([0.1, 0.05, 0.02]),
        box_yaw=0.1 * t,
        zmp_prediction=np.column_stack([np.linspace(0, 0.3, 200), np.zeros(200), np.zeros(200)]),
        soles=soles,
        mpc_solve_ms=0.4 + 0.1 * math.cos(t),
        margins=np.array([0.05, 0.02, 0.01]),
        com_reference=com + 0.001,
        **extra,
    )


def record_small_run(path: Path, full_body: bool = True, **kwargs: Any) -> Path | None:
    world = small_world()
    plan = small_plan(world)
    meshes = [cube("base_link", 0.1, (0.8, 0.8, 0.8, 1.0)), cube("torso/2", 0.15, (1, 0, 0, 1))]
    names = [m.name for m in meshes]
    with RunRecorder(path, foot_length=FOOT_LENGTH, foot_width=FOOT_WIDTH, **kwargs) as rec:
        rec.log_world(world)
        rec.log_candidate_plan(plan)
        rec.log_robot_meshes(meshes)
        current = plan
        for k in range(1, 51):
            t = 0.02 * k
            tick = tick_at(t, current, full_body)
            if full_body:
                rec.log_tick(tick)
            else:
                rec.log_tick(tick)
                rec.log_body_poses(
                    t, names, np.array([tick.com, tick.com]), np.tile([0, 0, 0, 1.0], (2, 1))
                )
            if k == 20:
                push = Push(t, 15.6, (0.0, 1.0, 0.0), 0.01)
                rec.log_push(t, push, tick.com, force=1400.0)
            if k % 5 == 0:
                adapted = None
                if k >= 25:
                    moved = [
                        replace(f, y=f.y + 0.05, t_ss=f.t_ss * 0.9) for f in current.steps[2:5]
                    ]
                    current = current.override(2, moved)
                    adapted = range(2, 5)
                    rec.log_fapa(t, 3.2, success=k != 30, adapted=k != 30)
                rec.log_plan(t, current, executed=2 + k // 25, adapted=adapted)
    return rec.close()
