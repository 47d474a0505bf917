"""Full-body Talos experiments: scenes × adaptation modes, the paper's pushes,
tolerated pushes beside the template's, and the real-time split.

Talos runs with noisy sensors (the default) and is judged by the physics: a run
survives when Talos has not fallen. The template runs with Talos' own gait
parameters (``robot="talos"``: η 3.40 s⁻¹, its kinematic region and sole).

    python experiments/talos/experiments.py [--only scenes|pushes|bisect|realtime]

Writes the tables to experiments/talos/results.md (and prints every figure);
the analysis beside them in that file is written by hand.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from fapa.run import RunConfig, RunResult, run
from fapa.sim.push import make_push

OUT = Path(__file__).resolve().parent
SCENES = ("empty", "two-patches", "stairs", "stairs-up-down")
MODES = ("none", "f-fapa", "v-fapa")
PAPER = [
    ("empty", "f-fapa", 15.6),
    ("two-patches", "f-fapa", 7.8),
    ("two-patches", "v-fapa", 15.6),
]
DIRECTION = (-2.0, -1.0, 0.0)


def landing_errors(res: RunResult) -> tuple[float, float]:
    """Max and mean horizontal landing error [m] of the measured soles vs the executed plan."""
    plan = res.plan
    assert plan is not None
    starts = plan.start_times
    errs = []
    for j in range(2, len(plan.steps)):
        k = round(starts[j] / 0.01) + 20  # 0.2 s into the double support: the sole has settled
        if k >= len(res.ticks):
            break
        sole = next(s for s in res.ticks[k].sole_measured if s.side == plan.steps[j].side)
        errs.append(float(np.linalg.norm(sole.position[:2] - plan.steps[j].position[:2])))
    return (max(errs), float(np.mean(errs))) if errs else (float("nan"), float("nan"))


def scenes() -> list[str]:
    rows = [
        "| scene | adapt | outcome | steps | landing error max / mean [mm] | CoM tracking max [mm] "
        "| capture-point estimate error p95 [mm] | MPC infeasible ticks | RTF |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scene in SCENES:
        for mode in MODES:
            res = run(RunConfig(scene=scene, plant="talos", adapt=mode), keep_ticks=True)
            s = res.summary
            mx, mean = landing_errors(res)
            com = max(t.tracking_error.get("com", 0.0) for t in res.ticks)
            rows.append(
                f"| {scene} | {mode} | {s['outcome']} | {s['steps_taken']}/{s['steps_planned']} | "
                f"{1e3 * mx:.1f} / {1e3 * mean:.1f} | {1e3 * com:.1f} | "
                f"{1e3 * s['estimation']['capture_point_m']['p95']:.1f} | {s['mpc']['infeasible']} | "
                f"{s['real_time_factor']} |"
            )
            print(rows[-1])
    return rows


def pushes() -> list[str]:
    rows = [
        "| scene | adapt | push | template (Talos' gait) | Talos | Talos MPC infeasible ticks "
        "| impulse [N·s] | Δv estimated / true [m/s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scene, mode, a in PAPER:
        push = make_push(4.5, a, DIRECTION)
        tmpl = run(RunConfig(scene=scene, robot="talos", adapt=mode, pushes=(push,))).summary
        tal = run(RunConfig(scene=scene, plant="talos", adapt=mode, pushes=(push,))).summary
        p = tal["pushes"][0]
        rows.append(
            f"| {scene} | {mode} | {a} m/s² at 4.5 s, (−2, −1, 0) | {tmpl['outcome']} | {tal['outcome']} | "
            f"{tal['mpc']['infeasible']} | "
            f"{p['impulse_Ns']:.2f} | {p['dv_estimated_along_mps']:.3f} / {p['dv_expected_mps']:.3f} |"
        )
        print(rows[-1])
    return rows


def _survives(plant: str, scene: str, mode: str, a: float) -> bool:
    push = make_push(4.5, a, DIRECTION)
    cfg = RunConfig(
        scene=scene, plant=plant, robot="talos", adapt=mode, pushes=(push,), duration=7.5
    )
    s = run(cfg).summary
    return s["outcome"] == "completed"


def _bisect(plant: str, scene: str, mode: str, hi: float = 40.0, tol: float = 0.25) -> float:
    lo = 0.0
    if _survives(plant, scene, mode, hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _survives(plant, scene, mode, mid):
            lo = mid
        else:
            hi = mid
    return lo


def bisect() -> list[str]:
    rows = [
        "| scene | adapt | template [m/s²] | Talos [m/s²] | Talos / template |",
        "| --- | --- | --- | --- | --- |",
    ]
    for scene in ("two-patches",):
        for mode in MODES:
            a_t = _bisect("template", scene, mode)
            a_r = _bisect("talos", scene, mode)
            ratio = a_r / a_t if a_t > 0 else float("nan")
            rows.append(f"| {scene} | {mode} | {a_t:.2f} | {a_r:.2f} | {ratio:.2f} |")
            print(rows[-1])
    return rows


def realtime() -> list[str]:
    rows = [
        "| run | RTF | MPC | FAPA | IK | mj_step | estimation | recording | tick total [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    from fapa.cli import DEFAULT_PUSHES
    from fapa.sim.push import parse_push

    default_pushes = tuple(parse_push(p) for p in DEFAULT_PUSHES)
    for label, cfg in (
        ("stairs, none, no push", RunConfig(scene="stairs", plant="talos")),
        (
            "stairs, v-fapa, default pushes",
            RunConfig(scene="stairs", plant="talos", adapt="v-fapa", pushes=default_pushes),
        ),
    ):
        for record in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                c = RunConfig(**{**cfg.__dict__, "rrd": Path(tmp) / "r.rrd" if record else None})
                s = run(c).summary
            tm = s["tick_ms"]
            total = tm["mpc"] + tm["fapa"] + tm["plant"] + tm["recording"]
            rows.append(
                f"| {label}{', recording' if record else ''} | {s['real_time_factor']} | {tm['mpc']:.2f} | "
                f"{tm['fapa']:.2f} | {tm.get('plant.ik', 0):.2f} | {tm.get('plant.mj_step', 0):.2f} | "
                f"{tm.get('plant.estimation', 0):.2f} | "
                f"{tm['recording']:.2f} | {total:.2f} |"
            )
            print(rows[-1])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("scenes", "pushes", "bisect", "realtime"))
    args = ap.parse_args()
    parts = []
    if args.only in (None, "scenes"):
        parts += ["## Scenes × adaptation modes (no push)", "", *scenes(), ""]
    if args.only in (None, "pushes"):
        parts += ["## The paper's pushes, template vs Talos", "", *pushes(), ""]
    if args.only in (None, "bisect"):
        parts += [
            "## Largest tolerated push, template vs Talos",
            "",
            "Push at 4.5 s for 0.01 s in direction (−2, −1, 0), bisection on [0, 40] m/s² to 0.25; "
            "survived: the template has no infeasible IS-MPC tick until 7.5 s, Talos has not "
            "fallen by 7.5 s (its MPC carries infeasible ticks through). The template uses "
            "Talos' gait parameters. `empty` in 9 directions: experiments/sweeps/results/talos*.",
            "",
            *bisect(),
            "",
        ]
    if args.only in (None, "realtime"):
        parts += ["## Real-time factor and tick split [ms per 10 ms tick]", "", *realtime(), ""]
    name = "results.md" if args.only is None else f"results-{args.only}.md"
    (OUT / name).write_text("# Full-body Talos experiments\n\n" + "\n".join(parts))
    print("wrote", OUT / name)


if __name__ == "__main__":
    main()
