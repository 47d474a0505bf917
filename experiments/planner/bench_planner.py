"""Benchmark: the footstep planner on generated worlds, and template runs of the plans.

For each robot's gait parameters and each kind of generated world, plans
seeds 0..N-1 (default 100) to the world's goal and reports the fraction
planned, the fraction of plans that pass ``validate_plan`` and the planning
time (planner build + search, the world's patches excluded) median and max.
It also times the shipped scenes (goal: the walk's last waypoint) and a 10 m
× 4 m field of random heights, then runs the template plant with F-FAPA and no
push on the first planned worlds of each kind (and, with --talos-runs, the
full-body Talos) and reports the fraction that completes. Writes the tables
to ``results.md`` beside this file (or --out), keeping its last section,
"On-line replanning", which ``replan_case.py`` writes.

    python experiments/planner/bench_planner.py [--seeds 100] [--runs 10] [--talos-runs 0]

Targets: ≥ 95 % planned, 100 % valid, planning ≤ 1 s for the shipped scenes
and the 10 m × 4 m world; every template run completes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from fapa import atomic
from fapa.errors import FapaError, NoPlanError, PlanError
from fapa.plan import Plan, validate_plan
from fapa.planner import FootstepPlanner, Pose
from fapa.planner.table import robot_params
from fapa.robot import RobotParams, load_robot
from fapa.run import RunConfig, run
from fapa.scene import available_scenes, load_scene
from fapa.world import World, build_world
from fapa.worlds import KINDS, GeneratedWorld, generate, write_scene

ROBOTS = ("template", "talos")

KEPT_SECTION = "## On-line replanning"
"""The section of the results that ``replan_case.py`` writes (kept, at the end)."""

BIG_WORLD = {"count": 17, "rows": 8}
"""random-heights parameters of the 10 m × 4 m world (17 × 8 cells of 0.5 m and two landings)."""


@dataclass
class Row:
    """Planning figures of one robot and one set of worlds."""

    planned: int = 0
    valid: int = 0
    total: int = 0
    times: list[float] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    failures: dict[str, int] = field(default_factory=dict)

    def cells(self) -> str:
        t = sorted(self.times) or [0.0]
        steps = statistics.median(self.steps) if self.steps else 0
        return (
            f"{self.planned}/{self.total} ({100.0 * self.planned / max(self.total, 1):.0f} %) | "
            f"{self.valid}/{self.planned} | {1e3 * statistics.median(t):.0f} | "
            f"{1e3 * t[-1]:.0f} | {steps:.0f}"
        )


def _world(g: GeneratedWorld, robot: RobotParams) -> World:
    b = robot.bounds
    return build_world(g.blocks, robot.foot_radius, b.dz.low, b.dz.high)


def _plan(world: World, robot: RobotParams, start: Pose, goal: Pose, row: Row) -> Plan | None:
    row.total += 1
    t0 = time.perf_counter()
    try:
        plan = FootstepPlanner(world, robot, robot_params(robot)).plan(start, goal)
    except NoPlanError as exc:
        row.times.append(time.perf_counter() - t0)
        reason = str(exc).split(":")[1].strip()[:60]
        row.failures[reason] = row.failures.get(reason, 0) + 1
        return None
    row.times.append(time.perf_counter() - t0)
    row.planned += 1
    row.steps.append(len(plan.steps))
    try:
        validate_plan(plan, world, robot)
        row.valid += 1
    except PlanError as exc:
        print(f"  INVALID plan: {exc}")
    return plan


def _runs(kind: str, seeds: list[int], plant: str, folder: Path) -> tuple[int, int, list[str]]:
    """(completed, runs, reasons of the others) of F-FAPA runs with no push."""
    done, notes = 0, []
    for seed in seeds:
        path = write_scene(generate(kind, seed), folder / f"{kind}-{seed}.toml")
        try:
            s = run(RunConfig(scene=str(path), plant=plant, adapt="f-fapa")).summary
        except FapaError as exc:
            notes.append(f"seed {seed}: {exc}")
            continue
        if s["outcome"] == "completed":
            done += 1
        else:
            notes.append(f"seed {seed}: {s['outcome']}: {s.get('reason', '')}")
    return done, len(seeds), notes


def _planning(name: str, seeds: int, planned: dict[str, list[int]]) -> list[str]:
    """The planning table of one robot's gait parameters; the planned seeds go to ``planned``."""
    robot = load_robot(name)
    lines = [
        f"## Gait parameters: {name}",
        "",
        "| worlds | planned | valid | median [ms] | max [ms] | footsteps (median) |",
        "|---|---|---|---|---|---|",
    ]
    for kind in KINDS:
        row = Row()
        for seed in range(seeds):
            g = generate(kind, seed)
            if _plan(_world(g, robot), robot, Pose(*g.start), Pose(*g.goal), row):
                planned.setdefault(kind, []).append(seed)
        lines.append(f"| {kind} | {row.cells()} |")
        print(f"{name} {kind}: {row.cells()} {row.failures or ''}")
    row = Row()
    for seed in range(10):
        g = generate("random-heights", seed, BIG_WORLD)
        _plan(_world(g, robot), robot, Pose(*g.start), Pose(*g.goal), row)
    lines.append(f"| 10 m × 4 m random-heights (10 seeds) | {row.cells()} |")
    print(f"{name} 10x4: {row.cells()}")
    for scene_name, _ in available_scenes():
        scene = load_scene(scene_name)
        world, _ = scene.build(robot)
        x, y = scene.plan["waypoints"][-1]
        row = Row()
        _plan(world, robot, Pose(0.0, 0.0, 0.0), Pose(x, y), row)
        lines.append(f"| scene {scene_name} | {row.cells()} |")
    return [*lines, ""]


def _running(plant: str, count: int, planned: dict[str, list[int]], folder: Path) -> list[str]:
    """The table of F-FAPA runs on the first ``count`` planned worlds of each kind."""
    lines = [f"## {plant} plant, F-FAPA, no push", "", "| worlds | completed |", "|---|---|"]
    notes: list[str] = []
    for kind in KINDS:
        done, n, why = _runs(kind, planned.get(kind, [])[:count], plant, folder)
        lines.append(f"| {kind} | {done}/{n} |")
        notes += [f"- {kind} {w}" for w in why]
        print(f"{plant} runs {kind}: {done}/{n}")
    if notes:
        lines += ["", "Runs that did not complete:", "", *notes]
    return [*lines, ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="worlds per kind (seeds 0..N-1)")
    ap.add_argument("--runs", type=int, default=10, help="template runs per kind")
    ap.add_argument("--talos-runs", type=int, default=0, help="full-body Talos runs per kind")
    ap.add_argument("--robots", default=",".join(ROBOTS), help="gait parameters to plan for")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("results.md"))
    args = ap.parse_args()
    lines = [
        "# Footstep planner benchmark",
        "",
        f"`python experiments/planner/bench_planner.py --seeds {args.seeds} --runs {args.runs} "
        f"--talos-runs {args.talos_runs}`",
        "",
        "Planning time: planner build (patch graph, lattice) + search, wall clock;",
        "the world's patches (fapa.world.build_world) are built before and not counted.",
        "Each robot plans with its own planner parameters (robots/NAME/robot.toml [planner]),",
        "as its runs do.",
        "",
    ]
    planned: dict[str, dict[str, list[int]]] = {}
    for name in args.robots.split(","):
        lines += _planning(name, args.seeds, planned.setdefault(name, {}))
    with tempfile.TemporaryDirectory() as tmp:
        for plant, count in (("template", args.runs), ("talos", args.talos_runs)):
            if count > 0:
                lines += _running(plant, count, planned.get(plant, {}), Path(tmp))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    lines += [f"Load average at the end (1, 5, 15 min): {load} on {os.cpu_count()} cores."]
    old = args.out.read_text() if args.out.exists() else ""
    kept = old[old.index(KEPT_SECTION) :] if KEPT_SECTION in old else ""
    atomic.write_text(args.out, "\n".join(lines) + "\n" + ("\n" + kept if kept else ""))
    print(f"results: {args.out}")


if __name__ == "__main__":
    main()
