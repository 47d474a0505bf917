"""Benchmark: the footstep planner on generated worlds, and template runs of the plans.

For each robot's gait parameters and each kind of generated world, plans
seeds 0..N-1 (default 100) to the world's goal and reports the fraction
planned, the fraction of plans that pass ``validate_plan`` and the planning
time (planner build + search, the world's patches excluded) median and max.
It also times the shipped scenes (goal: the walk's last waypoint) and a 10 m
× 4 m field of random heights, then runs the template plant with F-FAPA and no
push on the first planned worlds of each kind and reports the fraction that
completes. Writes the tables to ``results.md`` beside this file (or --out).

    python experiments/planner/bench_planner.py [--seeds 100] [--runs 10]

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

from fapa.errors import FapaError, NoPlanError, PlanError
from fapa.plan import Plan, validate_plan
from fapa.planner import FootstepPlanner, PlannerParams, Pose
from fapa.robot import RobotParams, load_robot
from fapa.run import RunConfig, run
from fapa.scene import available_scenes, load_scene
from fapa.world import World, build_world
from fapa.worlds import KINDS, GeneratedWorld, generate, write_scene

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
    return build_world(g.blocks, robot.foot_radius, b.dz_min, b.dz_max)


def _plan(world: World, robot: RobotParams, start: Pose, goal: Pose, row: Row) -> Plan | None:
    row.total += 1
    t0 = time.perf_counter()
    try:
        plan = FootstepPlanner(world, robot, PlannerParams()).plan(start, goal)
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


def _template_runs(kind: str, seeds: list[int], folder: Path) -> tuple[int, int, list[str]]:
    """(completed, runs, reasons of the others) of template F-FAPA runs, no push."""
    done, notes = 0, []
    for seed in seeds:
        path = write_scene(generate(kind, seed), folder / f"{kind}-{seed}.toml")
        try:
            s = run(RunConfig(scene=str(path), plant="template", adapt="f-fapa")).summary
        except FapaError as exc:
            notes.append(f"seed {seed}: {exc}")
            continue
        if s["outcome"] == "completed":
            done += 1
        else:
            notes.append(f"seed {seed}: {s['outcome']} {s.get('reason', '')}")
    return done, len(seeds), notes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="worlds per kind (seeds 0..N-1)")
    ap.add_argument("--runs", type=int, default=10, help="template runs per kind")
    ap.add_argument("--robots", default="template,talos", help="gait parameters to plan for")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("results.md"))
    args = ap.parse_args()
    lines = [
        "# Footstep planner benchmark",
        "",
        f"`python experiments/planner/bench_planner.py --seeds {args.seeds} --runs {args.runs}`",
        "",
        "Planning time: planner build (patch graph, lattice) + search, wall clock;",
        "the world's patches (fapa.world.build_world) are built before and not counted.",
        "",
    ]
    planned_seeds: dict[str, list[int]] = {k: [] for k in KINDS}
    for name in args.robots.split(","):
        robot = load_robot(name)
        lines += [
            f"## Gait parameters: {name}",
            "",
            "| worlds | planned | valid | median [ms] | max [ms] | footsteps (median) |",
            "|---|---|---|---|---|---|",
        ]
        for kind in KINDS:
            row = Row()
            for seed in range(args.seeds):
                g = generate(kind, seed)
                if _plan(_world(g, robot), robot, Pose(*g.start), Pose(*g.goal), row):
                    if name == "template":
                        planned_seeds[kind].append(seed)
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
        lines.append("")
    lines += [
        "## Template plant, F-FAPA, no push",
        "",
        "| worlds | completed |",
        "|---|---|",
    ]
    notes: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind in KINDS:
            done, n, why = _template_runs(kind, planned_seeds[kind][: args.runs], Path(tmp))
            lines.append(f"| {kind} | {done}/{n} |")
            notes += [f"- {kind} {w}" for w in why]
            print(f"template run {kind}: {done}/{n}")
    if notes:
        lines += ["", "Runs that did not complete:", "", *notes]
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    lines += ["", f"Load average at the end (1, 5, 15 min): {load} on {os.cpu_count()} cores."]
    args.out.write_text("\n".join(lines) + "\n")
    print(f"results: {args.out}")


if __name__ == "__main__":
    main()
