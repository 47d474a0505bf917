"""Static figures of a run (matplotlib, PNG), in the paper's colour scheme.

Candidate footsteps green, executed grey, the current adapted subplan red;
timing bands: double support green, single support blue. matplotlib is
imported only when a figure is drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fapa.plan import Footstep, Plan

if TYPE_CHECKING:
    from fapa.run import RunResult

CANDIDATE = "#2ca02c"
EXECUTED = "#7f7f7f"
ADAPTED = "#d62728"
DOUBLE = "#2ca02c"
SINGLE = "#1f77b4"


def _sole(
    ax: Any, f: Footstep, length: float, width: float, color: str, fill: bool, z: int
) -> None:
    from matplotlib.patches import Polygon

    c, s = math.cos(f.theta), math.sin(f.theta)
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [0.5 * length, 0.5 * width]
    pts = corners @ np.array([[c, s], [-s, c]]) + [f.x, f.y]
    ax.add_patch(
        Polygon(
            pts,
            closed=True,
            facecolor=color if fill else "none",
            edgecolor=color,
            alpha=0.45 if fill else 1.0,
            lw=1.2,
            zorder=z,
        )
    )


def timing_bands(ax: Any, plan: Plan, y: float, label: str, t_max: float | None = None) -> None:
    """Draw a plan's phases as a band at height y: double support green, single blue."""
    starts = plan.start_times
    for j in range(1, len(plan.steps)):
        f = plan.steps[j]
        last = j == len(plan.steps) - 1
        ax.barh(y, f.t_ds, left=starts[j], height=0.8, color=DOUBLE, edgecolor="white", lw=0.5)
        ax.barh(
            y,
            f.t_ss,
            left=starts[j] + f.t_ds,
            height=0.8,
            color="#cccccc" if last else SINGLE,
            edgecolor="white",
            lw=0.5,
        )
    ax.barh(y, plan.t_init, left=0.0, height=0.8, color="#cccccc", edgecolor="white", lw=0.5)
    ax.text(-0.1, y, label, ha="right", va="center", fontsize=8)
    if t_max is not None:
        ax.set_xlim(0, t_max)


def _patches(
    ax: Any, result: RunResult, xlim: tuple[float, float], ylim: tuple[float, float]
) -> None:
    """The world's patches, shaded by height and labelled with it."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    assert result.world is not None
    zs = [p.z for p in result.world.patches]
    zmin, zmax = min(zs), max(zs)
    cmap = plt.get_cmap("YlOrBr")
    for p in result.world.patches:
        shade = 0.05 + 0.3 * ((p.z - zmin) / (zmax - zmin) if zmax > zmin else 0.0)
        ax.add_patch(
            Polygon(
                p.vertices,
                closed=True,
                facecolor=cmap(shade),
                edgecolor="#b0a080",
                lw=0.6,
                zorder=0,
            )
        )
        cx, _ = p.centroid
        if xlim[0] < cx < xlim[1]:
            ax.text(cx, ylim[1] - 0.06, f"z={p.z:.2f}", fontsize=7, ha="center", color="#6b5a3a")


def _bands(
    bx: Any, result: RunResult, pushes: Sequence[tuple[float, np.ndarray, np.ndarray]]
) -> None:
    """The nominal and adapted timing bands, the run's end and the pushes."""
    assert result.plan is not None and result.candidate is not None
    t_end = result.ticks[-1].t if result.ticks else 0.0
    t_max = max(result.candidate.duration, result.plan.duration)
    timing_bands(bx, result.candidate, 1.0, "nominal", t_max)
    timing_bands(bx, result.plan, 0.0, "adapted", t_max)
    if result.ticks:
        bx.axvline(t_end, color="black", lw=0.8)
    for t, _, _ in pushes:
        bx.axvline(t, color=ADAPTED, lw=1.2, ls="--")
    bx.set_yticks([])
    bx.set_xlabel("t [s]")


def plot_run(
    result: RunResult,
    path: Path,
    foot: tuple[float, float],
    title: str = "",
    adapted: Sequence[tuple[int, Plan]] = (),
    pushes: Sequence[tuple[float, np.ndarray, np.ndarray]] = (),
) -> Path:
    """Top view (patches, footsteps, CoM, ZMP) over the timing bands, as a PNG.

    Args:
        result: a run with ``keep_ticks=True``.
        path: PNG file to write.
        foot: sole (length, width) [m].
        title: figure title.
        adapted: (first index l, plan) snapshots whose footsteps l..l+F are drawn red.
        pushes: (time, point, direction) arrows to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert result.world is not None and result.plan is not None and result.candidate is not None
    xs = np.array([f.x for f in result.candidate.steps] + [f.x for f in result.plan.steps])
    ys = np.array([f.y for f in result.candidate.steps] + [f.y for f in result.plan.steps])
    xlim = (xs.min() - 0.3, xs.max() + 0.3)
    ylim = (ys.min() - 0.3, ys.max() + 0.3)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    fig = plt.figure(figsize=(11, 11 * aspect + 1.9))
    gs = fig.add_gridspec(2, 1, height_ratios=[11 * aspect, 1.1], hspace=0.35)
    ax = fig.add_subplot(gs[0])
    _patches(ax, result, xlim, ylim)
    length, width = foot
    for f in result.candidate.steps:
        _sole(ax, f, length, width, CANDIDATE, False, 2)
    t_end = result.ticks[-1].t if result.ticks else 0.0
    starts = result.plan.start_times
    executed = [f for j, f in enumerate(result.plan.steps) if j < 2 or starts[j] <= t_end + 1e-9]
    for f in executed:
        _sole(ax, f, length, width, EXECUTED, True, 3)
    for l, snap in adapted:
        for f in snap.steps[l : l + 4]:
            _sole(ax, f, length, width, ADAPTED, False, 4)
    if result.ticks:
        com = np.array([t.com for t in result.ticks])
        zmp = np.array([t.zmp for t in result.ticks])
        ax.plot(com[:, 0], com[:, 1], color="#ff7f0e", lw=1.6, label="CoM", zorder=5)
        ax.plot(zmp[:, 0], zmp[:, 1], color="#9467bd", lw=1.0, label="ZMP", zorder=5)
    for _, point, d in pushes:
        ax.annotate(
            "",
            xy=(point[0], point[1]),
            xytext=(point[0] - 0.25 * d[0], point[1] - 0.25 * d[1]),
            arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 2},
            zorder=6,
        )
    ax.plot([], [], color=CANDIDATE, label="candidate")
    ax.plot([], [], color=EXECUTED, lw=6, alpha=0.5, label="executed")
    if adapted:
        ax.plot([], [], color=ADAPTED, label="adapted subplan")
    ax.set_aspect("equal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower right", fontsize=8, ncol=5)
    if title:
        ax.set_title(title, fontsize=10)
    _bands(fig.add_subplot(gs[1]), result, pushes)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
