"""Solve times of F-FAPA and V-FAPA, every solver, on random pushed states.

Kicks of up to 0.3 m/s in random horizontal directions at random times of the
nominal walks (found and not found alike). Times are the whole adaptation
(``AdaptResult.solve_time``: build, solves and verification), NLPs built ahead.

Usage: python experiments/fapa_dev/bench.py [cases per scene] [bonmin cases per scene]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
from fapa.adaptation import Fapa

from cases import MP, ROBOT, SCENES, kicked


def line(name: str, times: list[float], found: list[bool]) -> str:
    a = 1e3 * np.asarray(times)
    ok = a[np.asarray(found)]
    return (
        f"{name:16s} n={a.size:4d}  mean {a.mean():7.3f}  std {a.std():7.3f}  max {a.max():8.3f} ms"
        f"  | found {ok.size:3d}: mean {ok.mean():7.3f} max {ok.max():8.3f} ms"
    )


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    n_bonmin = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    rng = np.random.default_rng(2024)
    cases = {s: [kicked(rng, s) for _ in range(n)] for s in SCENES}
    print(f"load average at start {os.getloadavg()[0]:.2f}")
    runs = (
        ("f-fapa", ("default", "sqp", "ipopt"), ("empty", "two-patches", "stairs")),
        ("v-fapa", ("default", "ipopt", "bonmin"), ("two-patches", "stairs")),
    )
    for mode, solvers, scenes in runs:
        for solver in solvers:
            times, found = [], []
            for scene in scenes:
                world, plan = SCENES[scene]
                fapa = Fapa(ROBOT, world, MP, mode, solver)
                fapa.prepare(plan)
                subset = cases[scene] if solver != "bonmin" else cases[scene][:n_bonmin]
                for _, plan_, t, st, _ in subset:
                    res = fapa.adapt(st, plan_, plan_, t)
                    times.append(res.solve_time)
                    found.append(res.found)
            print(line(f"{mode} {solver}", times, found))
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        main()
        print(f"total {time.perf_counter() - t0:.1f} s")
