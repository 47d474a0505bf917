"""Reproduce the paper's simulations on the template plant.

    python experiments/reproduce_paper.py            # everything
    python experiments/reproduce_paper.py --only table|figures|solvers

Writes into experiments/paper/:
- ``reproduction.md``: for each of the paper's first three simulations, the
  largest tolerated push (bisection on the magnitude, same direction and
  time) with no adaptation, F-FAPA and V-FAPA, beside the paper's value;
- ``fig5_empty_ffapa.png``, ``fig6_two_patches_ffapa.png``,
  ``fig7_two_patches_vfapa.png``, ``fig1_stairs_vfapa.png``: top views
  (candidate, executed, adapted footsteps; CoM and ZMP; timing bands);
- ``table1_solvers.md``: mean / std / max FAPA solve time per solver
  (F-FAPA on ``empty``, V-FAPA on ``two-patches``) beside the paper's Table I.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from fapa.figures import plot_run
from fapa.robot import load_robot
from fapa.run import RunConfig, run
from fapa.sim.push import make_push

OUT = Path(__file__).resolve().parent / "paper"
DIRECTION = (-2.0, -1.0, 0.0)
T_PUSH = 4.5
SETTLE = 4.0  # a run that survives this long after the push has recovered

SIMULATIONS = [
    # (label, scene, mode the paper used, paper's tolerated push [m/s²])
    ("1: empty, F-FAPA", "empty", "f-fapa", 15.6),
    ("2: two-patches, F-FAPA", "two-patches", "f-fapa", 7.8),
    ("3: two-patches, V-FAPA", "two-patches", "v-fapa", 15.6),
]
STAIRS_PUSHES = [
    (4.5, 8.0, (-2.0, -1.0, 0.0)),
    (8.5, 8.0, (0.0, 1.0, 0.0)),
    (12.0, 6.0, (1.0, -1.0, 0.0)),
]
PAPER_TABLE_I = {
    ("f-fapa", "ipopt"): (20.7, 4.1, 46.7),
    ("f-fapa", "knitro"): (14.4, 3.2, 32.9),
    ("v-fapa", "bonmin"): (316.4, 207.5, 1209.8),
    ("v-fapa", "knitro"): (31.6, 39.3, 398.5),
}


def survives(scene: str, mode: str, magnitude: float, solver: str = "default") -> bool:
    push = make_push(T_PUSH, magnitude, DIRECTION)
    s = run(
        RunConfig(
            scene=scene, adapt=mode, fapa_solver=solver, pushes=(push,), duration=T_PUSH + SETTLE
        )
    ).summary
    return s["outcome"] == "completed"


def bisect(scene: str, mode: str, hi: float = 40.0, tol: float = 0.1) -> tuple[float, int]:
    """Largest tolerated magnitude in [0, hi] to ``tol`` [m/s²], and the runs it took."""
    lo, runs = 0.0, 0
    if survives(scene, mode, hi):
        return hi, 1
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        runs += 1
        if survives(scene, mode, mid):
            lo = mid
        else:
            hi = mid
    return lo, runs


def table() -> None:
    rows = [
        "| simulation | paper's push [m/s²] | none | F-FAPA | V-FAPA |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, scene, _mode, paper in SIMULATIONS:
        cells = []
        for mode in ("none", "f-fapa", "v-fapa"):
            t0 = time.perf_counter()
            value, runs = bisect(scene, mode)
            cells.append(f"{value:.2f}")
            print(
                f"{label:<26} {mode:<7} {value:6.2f} m/s²  ({runs} runs, {time.perf_counter() - t0:.0f} s)"
            )
        rows.append(f"| {label} | {paper} | " + " | ".join(cells) + " |")
    text = (
        "# Largest tolerated push, template plant\n\n"
        f"Push at t = {T_PUSH} s for 0.01 s in direction (−2, −1, 0); bisection on the magnitude "
        f"in [0, 40] m/s² to 0.1 m/s²; a run survives when it completes {SETTLE} s past the push "
        "with no infeasible IS-MPC tick. The paper reports the push each simulation tolerated, "
        "not a maximum.\n\n"
        + "\n".join(rows)
        + "\n\nRegenerate: `python experiments/reproduce_paper.py --only table`\n"
    )
    (OUT / "reproduction.md").write_text(text)
    print(text)


def _figure(
    scene: str,
    mode: str,
    pushes: list[tuple[float, float, tuple[float, float, float]]],
    name: str,
    title: str,
) -> None:
    robot = load_robot("template")
    cfg = RunConfig(scene=scene, adapt=mode, pushes=tuple(make_push(t, a, d) for t, a, d in pushes))
    res = run(cfg, keep_ticks=True)
    s = res.summary
    # Red: the subplan of the first override after each push.
    snaps = []
    for t, _a, _d in pushes:
        after = [(l, p) for (tt, l, p) in res.overrides if tt >= t]
        if after:
            snaps.append(after[0])
    arrows = []
    for t, _a, d in pushes:
        k = min(round(t / 0.01), len(res.ticks) - 1)
        u = np.asarray(d) / np.linalg.norm(d)
        arrows.append((t, res.ticks[k].com, u))
    plot_run(
        res,
        OUT / name,
        (robot.foot_length, robot.foot_width),
        f"{title} — {s['outcome']}",
        snaps,
        arrows,
    )
    print(f"{name}: {s['outcome']} t={s['t_end']} fapa={s['fapa']}")


def figures() -> None:
    _figure(
        "empty",
        "f-fapa",
        [(T_PUSH, 15.6, DIRECTION)],
        "fig5_empty_ffapa.png",
        "Fig. 5: empty, F-FAPA, 15.6 m/s² at 4.5 s",
    )
    _figure(
        "two-patches",
        "f-fapa",
        [(T_PUSH, 7.8, DIRECTION)],
        "fig6_two_patches_ffapa.png",
        "Fig. 6: two-patches, F-FAPA, 7.8 m/s² at 4.5 s",
    )
    _figure(
        "two-patches",
        "v-fapa",
        [(T_PUSH, 15.6, DIRECTION)],
        "fig7_two_patches_vfapa.png",
        "Fig. 7: two-patches, V-FAPA, 15.6 m/s² at 4.5 s",
    )
    _figure(
        "stairs",
        "v-fapa",
        STAIRS_PUSHES,
        "fig1_stairs_vfapa.png",
        "Fig. 1: stairs, V-FAPA, three pushes",
    )


def solvers() -> None:
    from fapa.adaptation import SOLVERS

    load0 = os.getloadavg()[0]
    rows = [
        "| algorithm | solver | mean [ms] | std [ms] | max [ms] | solves | paper mean / std / max [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for mode, scene, magnitude in (("f-fapa", "empty", 15.6), ("v-fapa", "two-patches", 15.6)):
        names = list(SOLVERS[mode])
        for solver in names:
            push = make_push(T_PUSH, magnitude, DIRECTION)
            s = run(RunConfig(scene=scene, adapt=mode, fapa_solver=solver, pushes=(push,))).summary
            f = s["fapa"]
            ms = f["solve_ms"]
            paper = PAPER_TABLE_I.get((mode, solver))
            ptxt = " / ".join(f"{v:.1f}" for v in paper) if paper else "—"
            rows.append(
                f"| {mode.upper()} | {solver} | {ms['mean']:.2f} | {ms['std']:.2f} | {ms['max']:.2f} | {f['solves']} | {ptxt} |"
            )
            print(rows[-1], s["outcome"])
    for (mode, solver), paper in PAPER_TABLE_I.items():
        if solver == "knitro":
            rows.append(
                f"| {mode.upper()} | knitro (not available) | — | — | — | — | {' / '.join(f'{v:.1f}' for v in paper)} |"
            )
    text = (
        "# FAPA solve time per solver (Table I)\n\n"
        "F-FAPA on `empty` and V-FAPA on `two-patches`, each with the paper's push "
        "(15.6 m/s² at 4.5 s, direction (−2, −1, 0)), template plant, whole run; "
        "one FAPA call per row of `solves` (V-FAPA's default searches the patch assignments "
        "by branch and bound within its budget, `exhaustive` enumerates them, each an NLP "
        "solve, inside one call). The paper's figures were measured in MATLAB "
        f"on a Ryzen 9 5900X; ours on a {os.cpu_count()}-core machine, load average "
        f"{load0:.2f} at the start and {os.getloadavg()[0]:.2f} at the end "
        "(other work shares it: the times scale with the load).\n\n"
        + "\n".join(rows)
        + "\n\nRegenerate: `python experiments/reproduce_paper.py --only solvers`\n"
    )
    (OUT / "table1_solvers.md").write_text(text)
    print(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("table", "figures", "solvers"), default=None)
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "figures"):
        figures()
    if args.only in (None, "solvers"):
        solvers()
    if args.only in (None, "table"):
        table()


if __name__ == "__main__":
    main()
