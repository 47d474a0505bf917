"""Benchmark: sweep throughput (runs per minute) with 1 and 2 local workers.

A fixed small sweep — the template `empty` scene, adapt none, 8 directions ×
4 magnitudes at 4.5 s, 3 s of settling after the push: 32 CPU-bound,
independent runs — is run into a fresh folder with each worker count,
``--repeat`` times (interleaved); the best wall time of each count is kept, as
the machine may be shared. The wall time includes starting the worker
processes; the CPU time of the worker processes shows the work is the same.

    python experiments/sweeps/bench.py [--workers 1 2] [--repeat 3]

Target: ≥ 1.8× the runs per minute from 1 to 2 workers on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from fapa.sweep import parse_spec, run_sweep

SPEC = {
    "description": "throughput benchmark",
    "scenes": ["empty"],
    "plants": ["template"],
    "adapt": ["none"],
    "directions": 8,
    "times": [4.5],
    "magnitudes": [1.0, 3.0, 5.0, 7.0],
    "settle": 3.0,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    spec = parse_spec(SPEC, name="bench")
    best: dict[int, tuple[float, float, int]] = {}
    for _ in range(args.repeat):
        for n in args.workers:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = os.times()
                result = run_sweep(spec, Path(tmp) / "out", workers=n)
                t1 = os.times()
            cpu = (t1.children_user - t0.children_user) + (t1.children_system - t0.children_system)
            if n not in best or result.wall_time_s < best[n][0]:
                best[n] = (result.wall_time_s, cpu, result.new_runs)
    base = None
    print(f"best of {args.repeat}")
    print(
        f"{'workers':>7} {'runs':>5} {'wall [s]':>9} {'worker CPU [s]':>15} {'runs/min':>9} {'speed-up':>9}"
    )
    for n in args.workers:
        wall, cpu, runs = best[n]
        rate = runs / wall * 60.0
        base = base or rate
        print(f"{n:>7} {runs:>5} {wall:>9.2f} {cpu:>15.2f} {rate:>9.1f} {rate / base:>8.2f}x")


if __name__ == "__main__":
    main()
