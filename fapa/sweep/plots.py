"""Plots of a push-recovery sweep (PNG files in its output folder).

* ``polar.png`` (``polar-<push>.png`` when several push times, phases or seeds
  were swept): the tolerated push [m/s²] against the push direction's azimuth,
  one curve per adaptation mode, one subplot per scene and plant. A case whose
  largest magnitude survived is drawn at that magnitude with an open marker; a
  case limited by an error or a timeout with a cross.
* ``heatmap-phase.png`` when gait phases were swept: phase × direction, the
  tolerated push in colour (the smallest over seeds), one row per scene and
  plant, one column per adaptation mode.

matplotlib draws without pyplot (no global figure state).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fapa import atomic
from fapa.errors import InputError
from fapa.sweep.report import CaseResult, push_label, summarize
from fapa.sweep.storage import read_rows, sweep_info

MODE_COLORS = {"none": "#7f7f7f", "f-fapa": "#1f77b4", "v-fapa": "#d62728"}


def _save(fig: Any, path: Path) -> Path:
    with atomic.AtomicPath(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip("."))
    return path


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", text).strip("-")


def _value(c: CaseResult) -> float:
    return c.tolerated if c.tolerated is not None else 0.0


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 3)
    return math.ceil(n / cols), cols


def plot_polar(results: Sequence[CaseResult], path: Path, title: str) -> Path:
    """Tolerated push per direction, a curve per mode, a subplot per scene/plant."""
    from matplotlib.figure import Figure

    panels = list(dict.fromkeys((c.scene, c.plant) for c in results))
    rows, cols = _grid(len(panels))
    fig = Figure(figsize=(4.6 * cols, 4.6 * rows), layout="constrained")
    fig.suptitle(title)
    for k, (scene, plant) in enumerate(panels):
        ax: Any = fig.add_subplot(rows, cols, k + 1, projection="polar")
        cs = [c for c in results if c.scene == scene and c.plant == plant]
        for mode in dict.fromkeys(c.adapt for c in cs):
            mc = sorted((c for c in cs if c.adapt == mode), key=lambda c: c.azimuth_deg)
            th = np.radians([c.azimuth_deg for c in mc])
            r = np.array([_value(c) for c in mc])
            color = MODE_COLORS.get(mode)
            if len(mc) >= 3:  # close the curve
                th_line, r_line = np.append(th, th[0] + 2 * np.pi), np.append(r, r[0])
            else:
                th_line, r_line = th, r
            ax.plot(th_line, r_line, "-", color=color, label=mode, lw=1.6)
            done = np.array([c.failed_at is not None for c in mc])
            broke = np.array([c.failed_outcome in ("error", "timeout") for c in mc])
            plain = done & ~broke
            ax.plot(th[plain], r[plain], "o", color=color, ms=4)
            ax.plot(th[~done], r[~done], "o", mfc="none", color=color, ms=6)
            ax.plot(th[broke], r[broke], "x", color=color, ms=7)
        ax.set_title(f"{scene}, {plant}", pad=14)
        ax.set_rlabel_position(112.5)
        ax.tick_params(labelsize=8)
        ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=8)
    fig.text(
        0.99, 0.005, "radius: tolerated push [m/s²]; angle: push azimuth", fontsize=8, ha="right"
    )
    return _save(fig, path)


def plot_phase_heatmap(results: Sequence[CaseResult], path: Path, title: str) -> Path:
    """Phase × direction heatmaps of the tolerated push (smallest over seeds)."""
    from matplotlib.figure import Figure

    panels = list(dict.fromkeys((c.scene, c.plant) for c in results))
    modes = list(dict.fromkeys(c.adapt for c in results))
    vmax = max((_value(c) for c in results), default=1.0) or 1.0
    fig = Figure(figsize=(4.2 * len(modes) + 1.0, 3.2 * len(panels)), layout="constrained")
    fig.suptitle(title)
    mesh = None
    for i, (scene, plant) in enumerate(panels):
        for j, mode in enumerate(modes):
            ax = fig.add_subplot(len(panels), len(modes), i * len(modes) + j + 1)
            cs = [c for c in results if (c.scene, c.plant, c.adapt) == (scene, plant, mode)]
            phases = sorted({c.phase for c in cs if c.phase is not None})
            azs = sorted({c.azimuth_deg for c in cs})
            grid = np.full((len(phases), len(azs)), np.nan)
            for c in cs:
                if c.phase is None:
                    continue
                a, b = phases.index(c.phase), azs.index(c.azimuth_deg)
                v = _value(c)
                grid[a, b] = v if np.isnan(grid[a, b]) else min(grid[a, b], v)
            mesh = ax.imshow(
                grid, origin="lower", aspect="auto", vmin=0.0, vmax=vmax, cmap="viridis"
            )
            ax.set_xticks(range(len(azs)), [f"{a:.0f}" for a in azs], fontsize=7, rotation=90)
            ax.set_yticks(range(len(phases)), [f"{p:g}" for p in phases], fontsize=8)
            step = next((c.phase_step for c in cs if c.phase_step is not None), None)
            ax.set_xlabel("push azimuth [°]", fontsize=8)
            ax.set_ylabel(f"phase of step {step}", fontsize=8)
            ax.set_title(f"{scene}, {plant}, {mode}", fontsize=9)
    if mesh is not None:
        fig.colorbar(mesh, ax=fig.axes, label="tolerated push [m/s²]", shrink=0.8)
    return _save(fig, path)


def plot_sweep(out: str | Path) -> list[Path]:
    """Write the plots of a sweep folder; returns their paths.

    Uses the runs of the cases of the last sweep written to the folder
    (``sweep.json``), or every recorded run when that file is missing.

    Raises:
        InputError: the folder holds no recorded runs.
    """
    out = Path(out)
    rows = read_rows(out)
    info = sweep_info(out)
    if info is not None:
        ids = set(info["case_ids"])
        rows = [r for r in rows if r["case_id"] in ids]
    if not rows:
        raise InputError(f"no sweep results in {str(out)!r} (expected runs/part-*.parquet)")
    results = summarize(rows, info["spec"] if info is not None else None)
    paths = []
    labels = list(dict.fromkeys(push_label(c) for c in results))
    for label in labels:
        sel = [c for c in results if push_label(c) == label]
        name = "polar.png" if len(labels) == 1 else f"polar-{_slug(label)}.png"
        paths.append(plot_polar(sel, out / name, f"tolerated push, push at {label}"))
    phased = [c for c in results if c.phase is not None]
    if phased:
        paths.append(
            plot_phase_heatmap(
                phased, out / "heatmap-phase.png", "tolerated push [m/s²] by gait phase"
            )
        )
    return paths
