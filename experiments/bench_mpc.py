"""Benchmark: IS-MPC solve time per tick (3 axes) and the template real-time factor.

Runs the `stairs` scene on the template plant with each IS-MPC backend, a few
times, and prints the solve-time distribution, the real-time factor and the
split of the tick time (MPC build + solve, plant, recording).

    python experiments/bench_mpc.py [--repeat 3] [--scene stairs]

Targets: median ≤ 0.3 ms, max ≤ 2 ms per tick (3 axes); real-time factor ≥ 20.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from fapa.run import RunConfig, run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="stairs")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"scene {args.scene}, template plant, adapt none, {args.repeat} runs per row")
    print(
        f"{'backend':<11} {'rec':<4} {'median':>8} {'p90':>8} {'max':>8} {'RTF':>7}   tick split [ms]"
    )
    for backend in ("structured", "proxsuite"):
        for record in (False, True):
            meds, p90s, maxs, rtfs, splits = [], [], [], [], []
            for _ in range(args.repeat):
                with tempfile.TemporaryDirectory() as tmp:
                    rrd = Path(tmp) / "bench.rrd" if record else None
                    s = run(RunConfig(scene=args.scene, mpc_solver=backend, rrd=rrd)).summary
                assert s["outcome"] == "completed", s["reason"]
                ms = s["mpc"]["solve_ms"]
                meds.append(ms["median"])
                p90s.append(ms["p90"])
                maxs.append(ms["max"])
                rtfs.append(s["real_time_factor"])
                splits.append([s["tick_ms"][k] for k in ("mpc", "plant", "recording")])
            sp = np.mean(splits, axis=0)
            print(
                f"{backend:<11} {'on' if record else 'off':<4} {np.median(meds):8.3f} {np.median(p90s):8.3f} "
                f"{max(maxs):8.3f} {np.median(rtfs):7.1f}   mpc {sp[0]:.3f}  plant {sp[1]:.3f}  "
                f"recording {sp[2]:.3f}"
            )
    print("solve times in ms per tick (all three axes); mpc split = build + solve")


if __name__ == "__main__":
    main()
