"""The summary of a sweep: the tolerated push per case, and the markdown table of ``summary.md``.

The *tolerated* push of a case is the largest magnitude up to which every
recorded run of the case survived (for a bisection: its final ``lo``); the
table also gives the smallest magnitude that did not survive.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fapa.sweep.cases import mode_label
from fapa.sweep.outcomes import RUN_OUTCOMES, SURVIVAL_RULE


@dataclass(frozen=True)
class CaseResult:
    """What a case tolerated.

    Attributes:
        case_id: the case.
        scene: scene.
        plant: plant.
        adapt: adaptation mode (:func:`fapa.sweep.cases.mode_label`: with
            ``, no replan`` when replanning was off).
        direction: push direction (3,).
        azimuth_deg: its azimuth [deg].
        t_push: push time [s].
        phase: gait phase, or None.
        phase_step: footstep of the phase, or None.
        seed: seed.
        tolerated: largest magnitude up to which every run survived [m/s²];
            None when the smallest run did not survive.
        failed_at: smallest magnitude that did not survive [m/s²]; None: all survived.
        failed_outcome: the outcome of that run.
        runs: recorded runs.
        monotone: False when some magnitude above ``failed_at`` survived.
    """

    case_id: str
    scene: str
    plant: str
    adapt: str
    direction: tuple[float, float, float]
    azimuth_deg: float
    t_push: float
    phase: float | None
    phase_step: int | None
    seed: int
    tolerated: float | None
    failed_at: float | None
    failed_outcome: str | None
    runs: int
    monotone: bool


def summarize(
    rows: Sequence[Mapping[str, Any]], order: Mapping[str, Sequence[str]] | None = None
) -> list[CaseResult]:
    """The tolerated push of every case in ``rows``.

    Args:
        rows: recorded runs (see :func:`read_rows`).
        order: list the scenes, plants and modes in this order (``scenes``,
            ``plants``, ``adapt`` lists, e.g. :meth:`SweepSpec.to_json`);
            default: alphabetical. Then by push time, seed and azimuth.
    """
    by_case: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(str(r["case_id"]), []).append(r)
    out = []
    for cid, rs in by_case.items():
        rs = sorted(rs, key=lambda r: float(r["magnitude"]))
        tolerated = None
        failed = None
        for r in rs:
            if not r["survived"]:
                failed = r
                break
            tolerated = float(r["magnitude"])
        monotone = failed is None or all(
            not r["survived"] for r in rs if float(r["magnitude"]) > float(failed["magnitude"])
        )
        r0 = rs[0]
        out.append(
            CaseResult(
                case_id=cid,
                scene=str(r0["scene"]),
                plant=str(r0["plant"]),
                adapt=mode_label(str(r0["adapt"]), r0.get("replan") is not False),
                direction=(float(r0["dir_x"]), float(r0["dir_y"]), float(r0["dir_z"])),
                azimuth_deg=float(r0["azimuth_deg"]),
                t_push=float(r0["t_push"]),
                phase=None if r0["phase"] is None else float(r0["phase"]),
                phase_step=None if r0["phase_step"] is None else int(r0["phase_step"]),
                seed=int(r0["seed"]),
                tolerated=tolerated,
                failed_at=None if failed is None else float(failed["magnitude"]),
                failed_outcome=None if failed is None else str(failed["outcome"]),
                runs=len(rs),
                monotone=monotone,
            )
        )
    order = order or {}

    def rank(key: str, value: str) -> tuple[int, str]:
        names = list(order.get(key, ()))
        return (names.index(value), "") if value in names else (len(names), value)

    out.sort(
        key=lambda c: (
            rank("scenes", c.scene),
            rank("plants", c.plant),
            c.t_push,
            c.seed,
            rank("adapt", c.adapt),
            c.azimuth_deg,
        )
    )
    return out


def push_label(c: CaseResult) -> str:
    """When the push of a case starts, for tables and plot titles."""
    if c.phase is not None:
        label = f"step {c.phase_step}, phase {c.phase:g} (t = {c.t_push:.3g} s)"
    else:
        label = f"t = {c.t_push:g} s"
    if c.seed:
        label += f", seed {c.seed}"
    return label


def cell(c: CaseResult) -> str:
    """A case's tolerated push as a table cell (see :func:`summary_markdown`)."""
    if c.tolerated is None:
        text = f"< {c.failed_at:.2f}" if c.failed_at is not None else "—"
    elif c.failed_at is None:
        text = f"≥ {c.tolerated:.2f}"
    else:
        text = f"{c.tolerated:.2f}"
    if c.failed_outcome in ("error", "timeout"):
        text += " †"
    if not c.monotone:
        text += " *"
    return text


def _fmt_dir(d: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in d) + ")"


def summary_markdown(
    results: Sequence[CaseResult], rows: Sequence[Mapping[str, Any]], title: str = ""
) -> str:
    """The summary table: tolerated push per direction (rows) and mode (columns)."""
    lines = [f"# Push-recovery sweep{': ' + title if title else ''}", ""]
    counts = {o: 0 for o in RUN_OUTCOMES}
    for r in rows:
        counts[str(r["outcome"])] = counts.get(str(r["outcome"]), 0) + 1
    lines += [
        f"{len(rows)} runs, {len(results)} cases; outcomes: "
        + ", ".join(f"{k} {v}" for k, v in counts.items()),
        "",
        "Tolerated push [m/s²]: the largest magnitude up to which every run of the case "
        f"survived ({SURVIVAL_RULE}); `≥ x`: the largest magnitude tried survived; "
        "`< x`: the smallest did not; † the first failure was an error or timeout; "
        "* a larger magnitude survived again.",
        "",
    ]
    groups: dict[tuple[str, str, str], list[CaseResult]] = {}
    for c in results:
        groups.setdefault((c.scene, c.plant, push_label(c)), []).append(c)
    lines += _world_kinds(results)
    for (scene, plant, label), cs in groups.items():
        lines += [f"## {scene}, {plant}, push at {label}", "", *_table(cs), ""]
    return "\n".join(lines)


def _world_kinds(results: Sequence[CaseResult]) -> list[str]:
    """Tolerated push per generated-world kind (scenes ``world:KIND:SEED``) and mode."""
    by: dict[tuple[str, str], dict[str, list[float]]] = {}
    worlds: dict[tuple[str, str], set[str]] = {}
    for c in results:
        if not c.scene.startswith("world:"):
            continue
        key = (c.scene.split(":")[1], c.plant)
        by.setdefault(key, {}).setdefault(c.adapt, []).append(c.tolerated or 0.0)
        worlds.setdefault(key, set()).add(c.scene)
    if not by:
        return []
    modes = list(dict.fromkeys(m for per in by.values() for m in per))
    lines = [
        "## Per world kind",
        "",
        "Tolerated push [m/s²] over every world of a kind and every direction: mean / min.",
        "",
        "| kind | plant | worlds | " + " | ".join(modes) + " |",
        "| --- | --- | ---: | " + " | ".join("---:" for _ in modes) + " |",
    ]
    for (kind, plant), per in by.items():
        cells = [f"{np.mean(per[m]):.2f} / {np.min(per[m]):.2f}" if m in per else "" for m in modes]
        n = len(worlds[(kind, plant)])
        lines.append(f"| {kind} | {plant} | {n} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _table(cs: Sequence[CaseResult]) -> list[str]:
    """The table of one scene, plant and push time: a row per direction, a column per mode."""
    modes = list(dict.fromkeys(c.adapt for c in cs))
    lines = ["| azimuth [°] | direction | " + " | ".join(modes) + " |"]
    lines.append("| ---: | :---: | " + " | ".join("---:" for _ in modes) + " |")
    by_dir: dict[tuple[float, float, float], dict[str, CaseResult]] = {}
    for c in cs:
        by_dir.setdefault(c.direction, {})[c.adapt] = c
    for d, per in sorted(by_dir.items(), key=lambda kv: next(iter(kv[1].values())).azimuth_deg):
        az = next(iter(per.values())).azimuth_deg
        cells = [cell(per[m]) if m in per else "" for m in modes]
        lines.append(f"| {az:.1f} | {_fmt_dir(d)} | " + " | ".join(cells) + " |")
    means = []
    for m in modes:
        vals = [c.tolerated or 0.0 for c in cs if c.adapt == m]
        means.append(f"{np.mean(vals):.2f} / {np.min(vals):.2f}" if vals else "")
    lines.append("| mean / min | | " + " | ".join(means) + " |")
    return lines
