"""A push that ends the run without on-line replanning and is recovered with it, as a figure.

    python experiments/planner/replan_case.py [--scene SCENE] [--push T:A:DX,DY,DZ[:DUR]]
        [--adapt f-fapa] [--budget-ms inf] [--out FILE.png] [--results FILE.md]

Runs the template plant twice on a scene planned to a goal (default: a
generated world, ``world:KIND:SEED``) with the same push, once with
``replan = False`` (``fapa run --no-replan``) and once with replanning, and
draws both runs from above side by side: the terrain, the footsteps of the
original candidate, those of each replanned candidate in its own colour, the
footsteps executed, the CoM path, the push, and each run's outcome. FAPA and
the replanning search run without a wall-time budget by default (``--budget-ms``
sets both, as ``fapa run --fapa-budget-ms`` and ``RunConfig.replan_budget_ms``):
near the largest push a run recovers from, whether a budgeted search finishes
in time depends on the machine's load, and so would the outcome. Prints
the two outcomes and writes the figure (default ``replan_case.png`` beside
this file) and the section "On-line replanning" of ``results.md`` beside it
(the tables above that section are ``bench_planner.py``'s).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from fapa import atomic, checks
from fapa.errors import FapaError
from fapa.plan import Footstep, Plan
from fapa.robot import RobotParams, load_robot
from fapa.run import RunConfig, RunResult, run
from fapa.scene import load_scene
from fapa.sim.push import Push, parse_push
from fapa.world import Block

HERE = Path(__file__).parent
SCENE = "world:random-heights:0"
"""The default scene: a generated world planned to its goal."""
PUSH = "4.5:13:1,1,0"
"""The default push (``fapa run --push`` format)."""
SECTION = "## On-line replanning"
"""Heading of the section of ``results.md`` this script writes (to the end of the file)."""

CANDIDATE = "#2ca02c"
REPLANNED = ("#1f77b4", "#9467bd", "#17becf", "#e377c2")
EXECUTED = "#303030"
COM = "#d62728"


@dataclass(frozen=True)
class Outcome:
    """One run of the case and what the figure draws of it.

    Attributes:
        replan: whether replanning was on.
        result: the run (ticks kept).
    """

    replan: bool
    result: RunResult

    @property
    def replans(self) -> list[tuple[float, int, Plan]]:
        """(time [s], first replanned footstep, plan) of each replan."""
        # A replan keeps the footstep being stepped to and starts after it; an
        # adaptation starts at the current footstep (see fapa.run).
        return [(t, j, p) for t, j, p in self.result.overrides if j == p.phase_at(t).step + 2]

    @property
    def label(self) -> str:
        s = self.result.summary
        what = "with replanning" if self.replan else "without replanning (--no-replan)"
        out = f"{what}: {s['outcome']}"
        if s["outcome"] != "completed":
            out += f"\n{s['reason'].split(' (')[0]}"
        elif self.replan:
            at = ", ".join(f"{t:.2f}" for t, _, _ in self.replans)
            out += f" after {len(self.replans)} replan(s) (t = {at} s)"
        return out


def run_case(scene: str, push: Push, adapt: str, budget_ms: float) -> tuple[Outcome, Outcome]:
    """The run without and with replanning (``budget_ms``: of FAPA and of a replan)."""
    config = RunConfig(
        scene=scene,
        plant="template",
        adapt=adapt,
        pushes=(push,),
        fapa_budget_ms=budget_ms,
        replan_budget_ms=budget_ms,
    )
    off = Outcome(False, run(replace(config, replan=False), keep_ticks=True))
    return off, Outcome(True, run(replace(config, replan=True), keep_ticks=True))


def _rectangle(x: float, y: float, lx: float, ly: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    corners = 0.5 * np.array([[lx, ly], [-lx, ly], [-lx, -ly], [lx, -ly]])
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def _blocks(ax: Axes, blocks: tuple[Block, ...]) -> None:
    zs = [b.z for b in blocks]
    lo, hi = min(zs), max(zs) + 1e-9
    for b in sorted(blocks, key=lambda b: b.z):
        shade = 0.92 - 0.35 * (b.z - lo) / (hi - lo)
        ax.add_patch(
            Polygon(
                _rectangle(b.x, b.y, b.lx, b.ly, b.yaw),
                closed=True,
                facecolor=(shade, shade, shade),
                edgecolor="#999999",
                linewidth=0.5,
            )
        )


def _feet(
    ax: Axes, steps: tuple[Footstep, ...], robot: RobotParams, color: str, **style: object
) -> None:
    for f in steps:
        corners = _rectangle(f.x, f.y, robot.foot_length, robot.foot_width, f.theta)
        ax.add_patch(Polygon(corners, closed=True, **{"edgecolor": color, **style}))


def _panel(ax: Axes, case: Outcome, candidate: Plan, robot: RobotParams, push: Push) -> None:
    res = case.result
    assert res.world is not None and res.plan is not None
    _blocks(ax, res.world.blocks)
    _feet(ax, candidate.steps, robot, CANDIDATE, fill=False, linewidth=1.2)
    t_end = res.ticks[-1].t if res.ticks else 0.0
    executed = res.plan.steps[: res.plan.executed(t_end)]
    _feet(ax, executed, robot, EXECUTED, facecolor=EXECUTED, alpha=0.45, linewidth=0.8)
    for i, (_, first, plan) in enumerate(case.replans):
        colour = REPLANNED[i % len(REPLANNED)]
        _feet(ax, plan.steps[first:], robot, colour, fill=False, linewidth=1.6, linestyle="--")
    com = np.array([tick.com for tick in res.ticks])
    ax.plot(com[:, 0], com[:, 1], color=COM, linewidth=1.5)
    at = com[int(np.argmin([abs(tick.t - push.t) for tick in res.ticks]))]
    horizontal = np.asarray(push.direction[:2], dtype=float)
    d = 0.25 * horizontal / max(float(np.linalg.norm(horizontal)), 1e-9)
    ax.annotate(
        "",
        xy=(at[0], at[1]),
        xytext=(at[0] - d[0], at[1] - d[1]),
        arrowprops={"arrowstyle": "-|>", "color": "#ff7f0e", "linewidth": 2.0},
    )
    if res.summary["outcome"] != "completed":
        ax.plot(com[-1, 0], com[-1, 1], "x", color=COM, markersize=12, markeredgewidth=2.5)
    ax.set_title(case.label, fontsize=10)
    ax.set_aspect("equal")


def draw(cases: tuple[Outcome, Outcome], candidate: Plan, robot: RobotParams, push: Push) -> Figure:
    """Both runs from above, side by side, with one legend."""
    fig = Figure(figsize=(13, 9))
    axes = fig.subplots(2, 1, sharex=True, sharey=True)
    for ax, case in zip(axes, cases, strict=True):
        _panel(ax, case, candidate, robot, push)
    for ax in axes:
        ax.set_ylabel("y [m]")
    axes[0].autoscale_view()
    handles = [
        Line2D([], [], color=CANDIDATE, label="original candidate footsteps"),
        Line2D([], [], color=REPLANNED[0], linestyle="--", label="replanned candidate"),
        Line2D([], [], color=EXECUTED, linewidth=6, alpha=0.45, label="executed footsteps"),
        Line2D([], [], color=COM, label="CoM path (x: run ended)"),
        Line2D([], [], color="#b0b0b0", linewidth=6, label="terrain blocks (darker: higher)"),
        Line2D([], [], color="#ff7f0e", marker=">", label=f"push: {_push_text(push)}"),
    ]
    axes[1].set_xlabel("x [m]")
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def _push_text(push: Push) -> str:
    d = ", ".join(f"{c:.2f}" for c in push.direction)
    return f"{push.magnitude:g} m/s² for {1e3 * push.duration:g} ms at t = {push.t:g} s along ({d})"


def section(args: argparse.Namespace, push: Push, cases: tuple[Outcome, Outcome], png: str) -> str:
    """The results.md section: the command, the figure and each run's outcome."""
    lines = [
        SECTION,
        "",
        f"`python experiments/planner/replan_case.py --scene {args.scene} --push {args.push}"
        f" --adapt {args.adapt} --budget-ms {args.budget_ms:g}`",
        "",
        f"The template plant with {args.adapt.upper()} on the same scene with the same push"
        f" ({_push_text(push)}), without (top) and with (bottom) on-line replanning."
        " F-FAPA keeps each footstep on the patch of its candidate footstep and V-FAPA"
        " looks three footsteps ahead; a replanned candidate may take other patches to"
        " the goal. FAPA and the replanning search run without a wall-time budget, so"
        " that the outcomes do not depend on the machine's load (the search times below are"
        " wall clock on a shared machine).",
        "",
        f"![without and with replanning]({png})",
        "",
        "| replanning | outcome | replans at [s] | replan search mean / max [ms] |"
        " footsteps executed |",
        "|---|---|---|---|---|",
    ]
    for case in cases:
        s, res = case.result.summary, case.result
        assert res.plan is not None
        p = s["planner"]
        ms = f"{p['solve_ms']['mean']:.0f} / {p['solve_ms']['max']:.0f}" if p else "-"
        n = res.plan.executed(res.ticks[-1].t)
        outcome = s["outcome"] + (f": {s['reason'].split(' (')[0]}" if s["reason"] else "")
        lines.append(
            f"| {'on' if case.replan else 'off'} | {outcome} | "
            f"{', '.join(f'{t:.2f}' for t, _, _ in case.replans) or '-'} | {ms} |"
            f" {n} of {len(res.plan.steps)} |"
        )
    return "\n".join(lines) + "\n"


def write_section(path: Path, text: str) -> None:
    """Replace the section from :data:`SECTION` to the end of ``path`` (or append it)."""
    old = path.read_text() if path.exists() else ""
    head = old[: old.index(SECTION)] if SECTION in old else old
    atomic.write_text(path, head.rstrip("\n") + "\n\n" + text if head.strip() else text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=SCENE, help=f"a scene planned to a goal (default {SCENE})")
    ap.add_argument("--push", default=PUSH, help=f"T:A:DX,DY,DZ[:DUR] (default {PUSH})")
    ap.add_argument("--adapt", default="f-fapa", choices=("f-fapa", "v-fapa"))
    ap.add_argument("--budget-ms", type=float, default=math.inf, help="FAPA and replan budget")
    ap.add_argument("--out", type=Path, default=HERE / "replan_case.png")
    ap.add_argument("--results", type=Path, default=HERE / "results.md")
    args = ap.parse_args()
    try:
        outputs = {"--out": args.out, "--results": args.results}
        checks.check_paths(outputs, {})
        for what, path in outputs.items():
            if not path.parent.is_dir():
                raise FapaError(f"{what} {path}: folder {path.parent} does not exist")
        push = parse_push(args.push)
        robot = load_robot("template")
        scene = load_scene(args.scene)
        if scene.plan.get("generator") != "planner":
            raise FapaError(f"scene {args.scene!r} is not planned to a goal: nothing to replan")
        _, candidate = scene.build(robot)
        cases = run_case(args.scene, push, args.adapt, args.budget_ms)
    except FapaError as exc:
        print(f"replan_case.py: error: {exc}", file=sys.stderr)
        return 2
    for case in cases:
        print(case.label.replace("\n", ": "))
        counted = (case.result.summary["planner"] or {}).get("replans", 0)
        if len(case.replans) != counted:
            print(f"warning: {len(case.replans)} replans drawn, {counted} counted", file=sys.stderr)
    fig = draw(cases, candidate, robot, push)
    with atomic.AtomicPath(args.out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    print(f"figure: {args.out}")
    png = args.out.name if args.out.parent == args.results.parent else str(args.out)
    write_section(args.results, section(args, push, cases, png))
    print(f"results: {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
