"""Benchmark: FAPA solve time per mode and solver, on random pushed states.

The states are those of the nominal runs of the shipped scenes (template plant,
no push), each given a CoM velocity kick of up to 0.3 m/s in a random
horizontal direction at a random time after 1 s; found and not found alike.
Times are whole adaptations (``AdaptResult.solve_time``: build, solves and the
independent check), with every NLP built ahead (``Fapa.prepare``). Each row
prints the time of all cases and of those found.

    python experiments/bench_fapa.py [--cases 60] [--bonmin-cases 20]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from fapa.adaptation import SOLVERS, AdaptInput, make_fapa
from fapa.mpc import LipState, MpcParams
from fapa.plan import Plan
from fapa.robot import load_robot
from fapa.run import RunConfig, run
from fapa.scene import load_scene
from fapa.world import World

SCENES = {"f-fapa": ("empty", "two-patches", "stairs"), "v-fapa": ("two-patches", "stairs")}


def kicked(
    rng: np.random.Generator, walk: list[tuple[float, LipState]], n: int
) -> list[tuple[float, LipState]]:
    """``n`` states of a walk after 1 s, each with a random horizontal velocity kick."""
    out = []
    for _ in range(n):
        t, st = walk[int(rng.integers(100, len(walk)))]
        ang = rng.uniform(0, 2 * np.pi)
        dv = rng.uniform(0, 0.3) * np.array([np.cos(ang), np.sin(ang), 0.0])
        out.append((t, LipState(st.com, st.com_velocity + dv, st.zmp)))
    return out


def nominal_walk(scene: str) -> list[tuple[float, LipState]]:
    """(t, LIP state) of every tick of the scene's nominal run (template plant)."""
    res = run(RunConfig(scene=scene), keep_ticks=True)
    assert res.summary["outcome"] == "completed", res.summary["reason"]
    return [(r.t, LipState(r.com, r.com_velocity, r.zmp)) for r in res.ticks]


def line(name: str, times: list[float], found: list[bool]) -> str:
    a = 1e3 * np.asarray(times)
    ok = a[np.asarray(found)]
    tail = f"mean {ok.mean():7.3f} max {ok.max():8.3f} ms" if ok.size else "—"
    return (
        f"{name:16s} n={a.size:4d}  mean {a.mean():7.3f}  std {a.std():7.3f}  max {a.max():8.3f} ms"
        f"  | found {ok.size:3d}: {tail}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=60, help="pushed states per scene")
    ap.add_argument("--bonmin-cases", type=int, default=20, help="of them, solved by bonmin")
    args = ap.parse_args()
    robot = load_robot("template")
    mp = MpcParams.for_robot(robot)
    rng = np.random.default_rng(2024)
    worlds: dict[str, tuple[World, Plan]] = {}
    cases: dict[str, list[tuple[float, LipState]]] = {}
    for scene in SCENES["f-fapa"]:
        worlds[scene] = load_scene(scene).build(robot)
        cases[scene] = kicked(rng, nominal_walk(scene), args.cases)
    print(f"load average at start {os.getloadavg()[0]:.2f}")
    for mode, scenes in SCENES.items():
        for solver in SOLVERS[mode]:
            times, found = [], []
            for scene in scenes:
                world, plan = worlds[scene]
                fapa = make_fapa(robot, world, mp, mode, solver)
                fapa.prepare(plan)
                subset = cases[scene][: args.bonmin_cases if solver == "bonmin" else None]
                for t, st in subset:
                    res = fapa.adapt(AdaptInput(st, plan, plan, t))
                    times.append(res.solve_time)
                    found.append(res.found)
            print(line(f"{mode} {solver}", times, found))
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        main()
        print(f"total {time.perf_counter() - t0:.1f} s")
