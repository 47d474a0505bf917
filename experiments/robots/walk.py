"""Walk a full-body robot over the shipped scenes × adaptation modes (no push) and print the figures.

    python experiments/robots/walk.py g1 [--scenes empty two-patches] [--modes none f-fapa]
        [--sensing noisy|ideal] [--seed 0]

Per run: the outcome, the footsteps taken (touchdowns sensed / planned), the
infeasible IS-MPC ticks (the least-violation solution was used), the landing
error (measured sole centre vs the executed plan's footstep, at the middle of
the double support after each landing: horizontal max / mean, vertical max),
the largest CoM tracking error of the whole-body controller, the 95th
percentile of the estimate's capture-point error against the simulation's
truth and the real-time factor. A scene
whose plan the robot's gait bounds refuse is reported with the refusal.
Timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
from typing import get_args

import numpy as np

from fapa.errors import FapaError
from fapa.run import RunConfig, RunResult, run
from fapa.scene import available_scenes
from fapa.sim.sensors import Sensing

MODES = ("none", "f-fapa", "v-fapa")


def landing_errors(res: RunResult) -> np.ndarray:
    """(N, 2) horizontal and vertical landing errors [m] of the footsteps that landed."""
    plan = res.plan
    assert plan is not None
    times = np.array([t.t for t in res.ticks])
    out = []
    for j in range(2, len(plan.steps)):
        f = plan.steps[j]
        k = int(np.argmin(np.abs(times - (plan.start_times[j] + 0.5 * f.t_ds))))
        if abs(times[k] - (plan.start_times[j] + 0.5 * f.t_ds)) > 0.011:
            break
        sole = next(s for s in res.ticks[k].sole_measured if s.side == f.side)
        d = sole.position - f.position
        out.append((float(np.linalg.norm(d[:2])), abs(float(d[2]))))
    return np.array(out).reshape(-1, 2)


def row(robot: str, scene: str, mode: str, sensing: Sensing = "noisy", seed: int = 0) -> str:
    config = RunConfig(scene=scene, plant=robot, adapt=mode, sensing=sensing, seed=seed)
    try:
        res = run(config, keep_ticks=True)
    except FapaError as exc:
        return f"| {scene} | {mode} | refused: {exc} | | | | | | |"
    s = res.summary
    err = landing_errors(res)
    com = max(t.tracking_error.get("com", 0.0) for t in res.ticks)
    land = (
        f"{1e3 * err[:, 0].max():.1f} / {1e3 * err[:, 0].mean():.1f} / {1e3 * err[:, 1].max():.1f}"
        if len(err)
        else "-"
    )
    outcome = s["outcome"] + (f" ({s['reason']})" if s["reason"] else "")
    capture = 1e3 * s["estimation"]["capture_point_m"]["p95"]
    return (
        f"| {scene} | {mode} | {outcome} | {s['steps_taken']}/{s['steps_planned']} | "
        f"{s['mpc']['infeasible']} | {land} | {1e3 * com:.1f} | {capture:.1f} | "
        f"{s['real_time_factor']} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", help="a full-body robot of robots/")
    ap.add_argument("--scenes", nargs="+", default=[name for name, _ in available_scenes()])
    ap.add_argument("--modes", nargs="+", default=list(MODES))
    ap.add_argument("--sensing", choices=get_args(Sensing), default="noisy")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    args = ap.parse_args()
    print(
        "| scene | adapt | outcome | steps | infeasible ticks | "
        "landing error xy max / mean, z max [mm] | CoM tracking max [mm] | "
        "capture-point error p95 [mm] | RTF |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for scene in args.scenes:
        for mode in args.modes:
            print(row(args.robot, scene, mode, args.sensing, args.seed), flush=True)


if __name__ == "__main__":
    main()
